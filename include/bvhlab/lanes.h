// N-lane float vectors for the wide nodes (GCC/Clang vector extensions: the compiler maps them
// onto whatever the target has, SSE, AVX2 or AVX-512, and onto scalar code elsewhere), and the
// one operation the extensions lack, a comparison's lanes as a bit mask.
#pragma once

#include <algorithm>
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

template <>
struct Lanes<16> {
    using F = float __attribute__((vector_size(64)));
    using I = std::int32_t __attribute__((vector_size(64)));
};

// N floats from memory, at any float alignment: one unaligned vector load where the target has
// one (a memcpy into the vector compiled to a load, a store and a reload in some loops).
template <int N>
[[nodiscard]] inline typename Lanes<N>::F load_lanes(const float* p) {
#if defined(__AVX512F__)
    if constexpr (N == 16) return reinterpret_cast<typename Lanes<16>::F>(_mm512_loadu_ps(p));
#endif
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
    else if constexpr (N == 8) return typename Lanes<8>::F{x, x, x, x, x, x, x, x};
    else return typename Lanes<16>::F{x, x, x, x, x, x, x, x, x, x, x, x, x, x, x, x};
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

// The largest lane (no lane NaN), halving the vector: log2(N) steps, not a chain of N.
template <int N>
[[nodiscard]] inline float max_lane(typename Lanes<N>::F v) {
    if constexpr (N == 4) {
        return std::max(std::max(v[0], v[1]), std::max(v[2], v[3]));
    } else {
        typename Lanes<N / 2>::F lo, hi;
        std::memcpy(&lo, &v, sizeof lo);
        std::memcpy(&hi, reinterpret_cast<const char*>(&v) + sizeof lo, sizeof hi);
        return max_lane<N / 2>(lane_max(lo, hi));
    }
}

// v where bit i of `bits` is set, `fill` elsewhere.
template <int N>
[[nodiscard]] inline typename Lanes<N>::F select_lanes(unsigned bits, typename Lanes<N>::F v, float fill) {
    typename Lanes<N>::I bit;
    for (int i = 0; i < N; ++i) bit[i] = std::int32_t(1u << i);
    return (bit & std::int32_t(bits)) != 0 ? v : splat<N>(fill);
}

// Bit i set where lane i of a comparison's result is true (all ones).
template <int N>
[[nodiscard]] inline unsigned mask_bits(typename Lanes<N>::I m) {
#if defined(__AVX__)
    if constexpr (N == 8) return unsigned(_mm256_movemask_ps(reinterpret_cast<__m256>(m)));
#endif
#if defined(__AVX512F__)
    if constexpr (N == 16) return unsigned(_mm512_cmpneq_epi32_mask(reinterpret_cast<__m512i>(m), _mm512_setzero_si512()));
#endif
#if defined(__SSE__)
    if constexpr (N == 4) return unsigned(_mm_movemask_ps(reinterpret_cast<__m128>(m)));
#endif
    unsigned bits = 0;
    for (int i = 0; i < N; ++i) bits |= unsigned(m[i] != 0) << i;
    return bits;
}

}  // namespace bvhlab
