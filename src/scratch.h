// The large temporary arrays of a build (the builder's references and nodes) and of a coherent
// batch (its keys, order and sorted rays), taken from a process-wide cache of blocks that
// earlier builds and batches gave back. A build touches tens of megabytes of temporaries on a
// large mesh; freshly mapped, each page costs a fault and the kernel's zeroing, a fifth of a
// single-threaded build's time on Sponza, a tenth of a scene batch's (perf). Programs that build
// or trace again and again (animation, parameter sweeps, the paper's suite) reuse the same
// pages instead.
// release_build_memory (build.h) gives the cached blocks back to the system.
#pragma once

#include <cstddef>
#include <type_traits>
#include <utility>

namespace bvhlab::detail {

// A block of at least `bytes` bytes, 64-byte aligned and uninitialised: a cached one where one
// is large enough (the smallest such), else a new one. `capacity` is set to its size.
[[nodiscard]] void* acquire_scratch(std::size_t bytes, std::size_t& capacity);
// Gives a block back to the cache, which keeps the largest, at most kScratchBlocks of them and
// kScratchBytes in all, and frees the rest (a block larger than that at once).
void release_scratch(void* block, std::size_t capacity) noexcept;
inline constexpr int kScratchBlocks = 8;
inline constexpr std::size_t kScratchBytes = std::size_t(256) << 20;

// n uninitialised T in a scratch block, given back when the array is destroyed.
template <class T>
class ScratchArray {
    static_assert(std::is_trivially_copyable_v<T> && std::is_trivially_destructible_v<T>);

public:
    ScratchArray() = default;
    explicit ScratchArray(std::size_t n) : size_(n) {
        if (n != 0) data_ = static_cast<T*>(acquire_scratch(n * sizeof(T), capacity_));
    }
    ScratchArray(ScratchArray&& other) noexcept { swap(other); }
    ScratchArray& operator=(ScratchArray&& other) noexcept {
        swap(other);
        return *this;
    }
    ~ScratchArray() {
        if (data_) release_scratch(data_, capacity_);
    }

    [[nodiscard]] std::size_t size() const { return size_; }
    [[nodiscard]] T* data() { return data_; }
    [[nodiscard]] const T* data() const { return data_; }
    [[nodiscard]] T* begin() { return data_; }
    [[nodiscard]] T* end() { return data_ + size_; }
    [[nodiscard]] const T* begin() const { return data_; }
    [[nodiscard]] const T* end() const { return data_ + size_; }
    [[nodiscard]] T& operator[](std::size_t i) { return data_[i]; }
    [[nodiscard]] const T& operator[](std::size_t i) const { return data_[i]; }

private:
    void swap(ScratchArray& other) noexcept {
        std::swap(data_, other.data_);
        std::swap(size_, other.size_);
        std::swap(capacity_, other.capacity_);
    }

    T* data_ = nullptr;
    std::size_t size_ = 0, capacity_ = 0;
};

}  // namespace bvhlab::detail
