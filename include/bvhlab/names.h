// The names of the library's enumerations, listed next to each enumeration in enumerator
// order: what parsing accepts, what error messages offer, and what the Python binding exports
// (so that no list of choices is written twice).
#pragma once

#include <array>
#include <cstddef>
#include <string>
#include <string_view>

#include "bvhlab/errors.h"

namespace bvhlab {

// "'a', 'b' or 'c'"
template <std::size_t N>
[[nodiscard]] std::string quoted_choices(const std::array<const char*, N>& names) {
    std::string out;
    for (std::size_t i = 0; i < N; ++i) {
        if (i > 0) out += i + 1 == N ? " or " : ", ";
        out += std::string("'") + names[i] + "'";
    }
    return out;
}

// The enumerator called `name`; Error (ParameterError unless given) "unknown <what> 'name'
// (expected ...)" for others.
template <class E, class Error = ParameterError, std::size_t N>
[[nodiscard]] E parse_name(const std::array<const char*, N>& names, std::string_view name, const char* what) {
    for (std::size_t i = 0; i < N; ++i)
        if (name == names[i]) return E(i);
    throw Error(std::string("unknown ") + what + " '" + std::string(name) + "' (expected " + quoted_choices(names) +
                ")");
}

}  // namespace bvhlab
