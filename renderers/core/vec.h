// Small vector types shared by host and device. Vec3<T> is the arithmetic type (float in the
// paper's variants, double in the reference); Vec3f/Vec4f are the storage types of the scene.
#pragma once

#include <cmath>
#include <cstdint>

#include "hd.h"

namespace raylab {

template <typename T>
struct Vec3 {
  T x, y, z;

  RAYLAB_HD constexpr Vec3() : x(0), y(0), z(0) {}
  RAYLAB_HD constexpr Vec3(T x_, T y_, T z_) : x(x_), y(y_), z(z_) {}
  RAYLAB_HD constexpr explicit Vec3(T s) : x(s), y(s), z(s) {}
  template <typename U>
  RAYLAB_HD constexpr explicit Vec3(const Vec3<U>& v) : x(T(v.x)), y(T(v.y)), z(T(v.z)) {}

  RAYLAB_HD constexpr T operator[](int i) const { return i == 0 ? x : (i == 1 ? y : z); }
  RAYLAB_HD constexpr Vec3 operator-() const { return {-x, -y, -z}; }
  RAYLAB_HD constexpr Vec3& operator+=(const Vec3& o) {
    x += o.x;
    y += o.y;
    z += o.z;
    return *this;
  }
  RAYLAB_HD constexpr Vec3& operator*=(T s) {
    x *= s;
    y *= s;
    z *= s;
    return *this;
  }
};

template <typename T>
RAYLAB_HD constexpr Vec3<T> operator+(const Vec3<T>& a, const Vec3<T>& b) {
  return {a.x + b.x, a.y + b.y, a.z + b.z};
}
template <typename T>
RAYLAB_HD constexpr Vec3<T> operator-(const Vec3<T>& a, const Vec3<T>& b) {
  return {a.x - b.x, a.y - b.y, a.z - b.z};
}
template <typename T>
RAYLAB_HD constexpr Vec3<T> operator*(const Vec3<T>& a, const Vec3<T>& b) {
  return {a.x * b.x, a.y * b.y, a.z * b.z};
}
template <typename T>
RAYLAB_HD constexpr Vec3<T> operator*(const Vec3<T>& a, T s) {
  return {a.x * s, a.y * s, a.z * s};
}
template <typename T>
RAYLAB_HD constexpr Vec3<T> operator*(T s, const Vec3<T>& a) {
  return {a.x * s, a.y * s, a.z * s};
}
template <typename T>
RAYLAB_HD constexpr Vec3<T> operator/(const Vec3<T>& a, T s) {
  return {a.x / s, a.y / s, a.z / s};
}
template <typename T>
RAYLAB_HD constexpr T dot(const Vec3<T>& a, const Vec3<T>& b) {
  return a.x * b.x + a.y * b.y + a.z * b.z;
}
template <typename T>
RAYLAB_HD constexpr Vec3<T> cross(const Vec3<T>& a, const Vec3<T>& b) {
  return {a.y * b.z - a.z * b.y, a.z * b.x - a.x * b.z, a.x * b.y - a.y * b.x};
}
template <typename T>
RAYLAB_HD inline T length(const Vec3<T>& a) {
  return std::sqrt(dot(a, a));
}
template <typename T>
RAYLAB_HD inline Vec3<T> normalize(const Vec3<T>& a) {
  return a * (T(1) / std::sqrt(dot(a, a)));
}
template <typename T>
RAYLAB_HD constexpr T max_abs_component(const Vec3<T>& a) {
  T ax = a.x < 0 ? -a.x : a.x, ay = a.y < 0 ? -a.y : a.y, az = a.z < 0 ? -a.z : a.z;
  T m = ax > ay ? ax : ay;
  return m > az ? m : az;
}

using Vec3f = Vec3<float>;
using Vec3d = Vec3<double>;

// Sphere storage: centre and radius in one 16-byte record, so a warp reads one aligned vector
// per sphere (one 128-bit load) instead of four scalars.
struct alignas(16) Vec4f {
  float x, y, z, w;
};

struct Vec3u {
  uint32_t x, y, z;
};

}  // namespace raylab
