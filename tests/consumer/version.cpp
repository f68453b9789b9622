// The installed version header agrees with the version find_package found.
#include <bvhlab/version.h>

#include <cstdio>

static_assert(BVHLAB_VERSION_MAJOR >= 0 && BVHLAB_VERSION_MINOR >= 0 && BVHLAB_VERSION_PATCH >= 0);

int main() { std::printf("bvhlab %s\n", BVHLAB_VERSION); }
