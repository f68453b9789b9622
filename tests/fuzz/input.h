// Reading a fuzzer's bytes as values: each read takes the next bytes, or fails at the end.
#pragma once

#include <cstddef>
#include <cstdint>
#include <cstring>

namespace bvhlab::fuzz {

class Input {
public:
    Input(const std::uint8_t* data, std::size_t size) : p_(data), n_(size) {}

    template <class T>
    bool read(T& v) {
        if (n_ < sizeof(T)) return false;
        std::memcpy(&v, p_, sizeof(T));
        p_ += sizeof(T);
        n_ -= sizeof(T);
        return true;
    }
    // A float either as raw bits (NaN, infinities, huge and tiny values) or, with `grid`, a
    // small integer step (exactly shared edges, zero edge functions, axis-aligned rays).
    bool coordinate(float& v, bool grid) {
        if (!grid) return read(v);
        std::int8_t s;
        if (!read(s)) return false;
        v = float(s) / 8.0f;
        return true;
    }

private:
    const std::uint8_t* p_;
    std::size_t n_;
};

}  // namespace bvhlab::fuzz
