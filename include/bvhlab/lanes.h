// N-lane float vectors for the wide nodes (GCC/Clang vector extensions: the compiler maps them
// onto whatever the target has, SSE, AVX2 or AVX-512, and onto scalar code elsewhere), and the
// one operation the extensions lack, a comparison's lanes as a bit mask.
#pragma once

#include <cstdint>
#include <cstring>

#if defined(__SSE__)
#include <immintrin.h>
#endif

namespace bvhlab {

template <int N>
struct Lanes;

template <>
struct Lanes<4> {
    using F = float __attribute__((vector_size(16)));
    using I = std::int32_t __attribute__((vector_size(16)));
};

template <>
struct Lanes<8> {
    using F = float __attribute__((vector_size(32)));
    using I = std::int32_t __attribute__((vector_size(32)));
};

// N floats from memory, at any float alignment: one unaligned vector load where the target has
// one (a memcpy into the vector compiled to a load, a store and a reload in some loops).
template <int N>
[[nodiscard]] inline typename Lanes<N>::F load_lanes(const float* p) {
#if defined(__AVX__)
    if constexpr (N == 8) return reinterpret_cast<typename Lanes<8>::F>(_mm256_loadu_ps(p));
#endif
#if defined(__SSE__)
    if constexpr (N == 4) return reinterpret_cast<typename Lanes<4>::F>(_mm_loadu_ps(p));
#endif
    typename Lanes<N>::F v;
    std::memcpy(&v, p, sizeof(v));
    return v;
}

// Every lane x (one broadcast instruction, where a lane-by-lane loop would insert each).
template <int N>
[[nodiscard]] inline typename Lanes<N>::F splat(float x) {
    if constexpr (N == 4) return typename Lanes<4>::F{x, x, x, x};
    else return typename Lanes<8>::F{x, x, x, x, x, x, x, x};
}

// Lane by lane minimum and maximum (V: a Lanes<N>::F).
template <class V>
[[nodiscard]] inline V lane_min(V a, V b) {
    return a < b ? a : b;
}
template <class V>
[[nodiscard]] inline V lane_max(V a, V b) {
    return a > b ? a : b;
}

// Bit i set where lane i of a comparison's result is true (all ones).
template <int N>
[[nodiscard]] inline unsigned mask_bits(typename Lanes<N>::I m) {
#if defined(__AVX__)
    if constexpr (N == 8) return unsigned(_mm256_movemask_ps(reinterpret_cast<__m256>(m)));
#endif
#if defined(__SSE__)
    if constexpr (N == 4) return unsigned(_mm_movemask_ps(reinterpret_cast<__m128>(m)));
#endif
    unsigned bits = 0;
    for (int i = 0; i < N; ++i) bits |= unsigned(m[i] != 0) << i;
    return bits;
}

}  // namespace bvhlab
