#include "scratch.h"

#include <algorithm>
#include <mutex>
#include <vector>

#include "bvhlab/build.h"
#include "bvhlab/bvh.h"

namespace bvhlab {
namespace detail {
namespace {

struct Block {
    void* data;
    std::size_t capacity;
};

constexpr std::size_t kAlignment = 64;

struct Cache {
    std::mutex mutex;
    std::vector<Block> blocks;  // at most kScratchBlocks, kScratchBytes in all
    std::size_t bytes = 0;

    Cache() { blocks.reserve(kScratchBlocks + 1); }  // giving a block back allocates nothing
    ~Cache() { free_all(); }
    void free_all() {
        for (const Block& b : blocks) free_aligned(b.data, kAlignment);
        blocks.clear();
        bytes = 0;
    }
};

Cache& cache() {
    static Cache instance;
    return instance;
}

}  // namespace

void* acquire_scratch(std::size_t bytes, std::size_t& capacity) {
    {
        Cache& c = cache();
        const std::lock_guard lock(c.mutex);
        auto best = c.blocks.end();
        for (auto it = c.blocks.begin(); it != c.blocks.end(); ++it)
            if (it->capacity >= bytes && (best == c.blocks.end() || it->capacity < best->capacity)) best = it;
        if (best != c.blocks.end()) {
            const Block b = *best;
            c.blocks.erase(best);
            c.bytes -= b.capacity;
            capacity = b.capacity;
            return b.data;
        }
    }
    capacity = bytes;
    return allocate_aligned(bytes, kAlignment);
}

void release_scratch(void* block, std::size_t capacity) noexcept {
    // The blocks to give back to the system, freed once the lock is let go.
    Block dropped[kScratchBlocks + 1];
    int n = 0;
    if (capacity > kScratchBytes) {
        dropped[n++] = {block, capacity};
    } else {
        Cache& c = cache();
        const std::lock_guard lock(c.mutex);
        c.blocks.push_back({block, capacity});
        c.bytes += capacity;
        // Over a limit: the smallest blocks go.
        while (int(c.blocks.size()) > kScratchBlocks || c.bytes > kScratchBytes) {
            const auto smallest = std::min_element(
                c.blocks.begin(), c.blocks.end(), [](const Block& a, const Block& b) { return a.capacity < b.capacity; });
            c.bytes -= smallest->capacity;
            dropped[n++] = *smallest;
            c.blocks.erase(smallest);
        }
    }
    for (int i = 0; i < n; ++i) free_aligned(dropped[i].data, kAlignment);
}

}  // namespace detail

void release_build_memory() {
    detail::Cache& c = detail::cache();
    const std::lock_guard lock(c.mutex);
    c.free_all();
}

}  // namespace bvhlab
