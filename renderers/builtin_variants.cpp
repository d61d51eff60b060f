// The list of built-in variants. Each register_* function lives in its variant's own file.
#include "renderers/registry.h"

namespace raylab {

void register_builtin_variants(Registry& registry) {
  (void)registry;
}

}  // namespace raylab
