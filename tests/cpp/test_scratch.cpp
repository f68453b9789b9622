// The cache of a build's temporary blocks (src/scratch.h).
#include <gtest/gtest.h>

#include <cstdint>
#include <utility>
#include <vector>

#include "bvhlab/build.h"
#include "scratch.h"

using namespace bvhlab;

TEST(Scratch, AGivenBackBlockServesTheNextRequestThatFits) {
    release_build_memory();
    std::size_t capacity = 0;
    void* block = detail::acquire_scratch(std::size_t(1) << 20, capacity);
    EXPECT_GE(capacity, std::size_t(1) << 20);
    EXPECT_EQ(reinterpret_cast<std::uintptr_t>(block) % 64, 0u);
    detail::release_scratch(block, capacity);
    std::size_t again = 0;
    EXPECT_EQ(detail::acquire_scratch(1000, again), block);  // the smallest cached block that fits
    EXPECT_EQ(again, capacity);
    detail::release_scratch(block, again);
    release_build_memory();
}

TEST(Scratch, ArraysGiveTheirBlocksBackAndMove) {
    release_build_memory();
    const void* first = nullptr;
    {
        detail::ScratchArray<std::uint32_t> a(1000);
        first = a.data();
        for (std::size_t i = 0; i < a.size(); ++i) a[i] = std::uint32_t(i);
        detail::ScratchArray<std::uint32_t> b = std::move(a);
        EXPECT_EQ(b.data(), first);
        EXPECT_EQ(b.size(), 1000u);
        EXPECT_EQ(b[999], 999u);
        EXPECT_EQ(a.data(), nullptr);
    }
    const detail::ScratchArray<std::uint32_t> c(500);  // the same block, given back by b
    EXPECT_EQ(c.data(), first);
    release_build_memory();
}
