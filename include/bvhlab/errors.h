// What the library throws for bad input, one type per kind of input, so that callers (and the
// Python package, which maps each to an exception class of its own) tell them apart by type.
// Each message names the problem: the field, the element and the value.
#pragma once

#include <stdexcept>

namespace bvhlab {

// A mesh that cannot be used: no faces, a non-finite or huge coordinate, a corner out of range.
struct MeshError : std::invalid_argument {
    using std::invalid_argument::invalid_argument;
};

// A ray that cannot be traced: a non-finite origin, a zero or out-of-range direction, tmin > tmax.
struct RayError : std::invalid_argument {
    using std::invalid_argument::invalid_argument;
};

// A build, collapse, scene or top-level parameter outside its range, or a build that lacks
// what its parameters need (PAH without an area).
struct ParameterError : std::invalid_argument {
    using std::invalid_argument::invalid_argument;
};

// An influence area that cannot be made (a zero direction, a negative depth, a field of view
// out of range), or one that does not fit the scene it is given to.
struct AreaError : std::invalid_argument {
    using std::invalid_argument::invalid_argument;
};

// A saved file that is not one, is corrupt, holds something else, or was written in a format
// version this library does not read (archive.h).
struct ArchiveError : std::runtime_error {
    using std::runtime_error::runtime_error;
};

}  // namespace bvhlab
