#include "scratch.h"

#include <algorithm>
#include <mutex>
#include <new>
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

constexpr std::align_val_t kAlignment{64};

struct Cache {
    std::mutex mutex;
    std::vector<Block> blocks;  // at most kScratchBlocks

    ~Cache() {
        for (const Block& b : blocks) ::operator delete(b.data, kAlignment);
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
            capacity = b.capacity;
            return b.data;
        }
    }
    capacity = bytes;
    return allocate_aligned(bytes, std::size_t(kAlignment));
}

void release_scratch(void* block, std::size_t capacity) noexcept {
    Block freed{block, capacity};
    {
        Cache& c = cache();
        const std::lock_guard lock(c.mutex);
        c.blocks.push_back(freed);
        if (int(c.blocks.size()) <= kScratchBlocks) return;
        // Over the limit: the smallest block goes.
        const auto smallest = std::min_element(c.blocks.begin(), c.blocks.end(),
                                               [](const Block& a, const Block& b) { return a.capacity < b.capacity; });
        freed = *smallest;
        c.blocks.erase(smallest);
    }
    ::operator delete(freed.data, kAlignment);
}

}  // namespace detail

void release_build_memory() {
    std::vector<detail::Block> blocks;
    {
        detail::Cache& c = detail::cache();
        const std::lock_guard lock(c.mutex);
        blocks.swap(c.blocks);
    }
    for (const detail::Block& b : blocks) ::operator delete(b.data, detail::kAlignment);
}

}  // namespace bvhlab
