// A triangle cut by an axis-aligned plane, for spatial splits (build.h, ReferenceSplitter): the
// boxes of its parts either side, within the box a reference stands for.
#pragma once

#include "bvhlab/geometry.h"
#include "bvhlab/intersect.h"

namespace bvhlab {

// `left` bounds the points of `tri` inside `box` with x[axis] <= position, `right` those with
// x[axis] >= position; a side the triangle does not reach inside `box` is an empty box. Where
// an edge crosses the plane the crossing is computed in double and bounded a little more than
// a float step either way, so each box holds its part whole (a box that missed a sliver would
// hide hits there).
void split_triangle(const Triangle& tri, const Aabb& box, int axis, float position, Aabb& left, Aabb& right);

}  // namespace bvhlab
