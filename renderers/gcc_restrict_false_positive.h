// GCC 12's false -Wrestrict in libstdc++ (GCC bugs 105329 and 105651): at -O3, a short literal
// put in front of a std::string ("x" + s, which is s.insert(0, "x")) is inlined down to a memcpy
// in char_traits.h whose bounds GCC cannot tell apart, and it warns that source and destination
// "may overlap up to 9223372036854775813 bytes". They cannot: the string code is right. The pair
// below turns -Wrestrict off for the statement between them and nothing else, so that a Release
// build's log shows only real warnings:
//
//   RAYLAB_IGNORE_GCC_RESTRICT_BEGIN  // "x" + std::string: GCC 12's false -Wrestrict
//   return "x" + std::to_string(n);
//   RAYLAB_IGNORE_GCC_RESTRICT_END
//
// Other compilers see nothing (clang knows no -Wrestrict and would warn about the pragma).
#pragma once

#if defined(__GNUC__) && !defined(__clang__)
#define RAYLAB_IGNORE_GCC_RESTRICT_BEGIN \
  _Pragma("GCC diagnostic push") _Pragma("GCC diagnostic ignored \"-Wrestrict\"")
#define RAYLAB_IGNORE_GCC_RESTRICT_END _Pragma("GCC diagnostic pop")
#else
#define RAYLAB_IGNORE_GCC_RESTRICT_BEGIN
#define RAYLAB_IGNORE_GCC_RESTRICT_END
#endif
