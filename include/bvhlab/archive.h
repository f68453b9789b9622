// The binary format of saved trees and scenes: a magic, the format version, what the file
// holds, the payload's length, the payload and its checksum. Values are little-endian, as
// this library's targets are; a reader checks everything before it trusts a byte.
#pragma once

#include <cstddef>
#include <cstdint>
#include <cstring>
#include <string>
#include <string_view>
#include <type_traits>
#include <vector>

#include "bvhlab/errors.h"

namespace bvhlab {

// Version 1 is the first; a later version that changes the layout gets the next number, and
// the reader either still reads the older ones or refuses them by number.
inline constexpr std::uint32_t kArchiveVersion = 1;
inline constexpr std::uint32_t kOldestReadableArchiveVersion = 1;

enum class ArchiveKind : std::uint32_t {
    triangle_bvh = 1,  // TriangleBvh::save
    scene = 2,         // Scene::save (the areas are the caller's, as for the constructor)
    python = 3,        // the Python package's saved Bvh or Scene (metadata, mesh, the above)
};

[[nodiscard]] const char* archive_kind_name(ArchiveKind kind);

// 64-bit checksum of bytes (FNV-1a over 8-byte words in four lanes): catches corruption, not
// tampering.
[[nodiscard]] std::uint64_t checksum(std::string_view bytes);

class ArchiveWriter {
public:
    // The header's room is kept at the front of the one buffer the file is written into.
    explicit ArchiveWriter(ArchiveKind kind);

    // Room for `bytes` more payload, so that large arrays are not copied as the buffer grows.
    void reserve(std::size_t bytes) { file_.reserve(file_.size() + bytes + 8); }

    template <class T>
    void value(const T& v) {
        static_assert(std::is_trivially_copyable_v<T>);
        bytes(&v, sizeof(T));
    }
    // A length-prefixed array of trivially copyable elements.
    template <class Vector>
    void array(const Vector& v) {
        static_assert(std::is_trivially_copyable_v<typename Vector::value_type>);
        value(std::uint64_t(v.size()));
        bytes(v.data(), v.size() * sizeof(typename Vector::value_type));
    }
    void string(std::string_view s) {
        value(std::uint64_t(s.size()));
        bytes(s.data(), s.size());
    }
    // A string padded with zeros to a multiple of 8 bytes, so that what follows stays aligned
    // (a reader's views of blobs can then be read as arrays in place).
    void blob(std::string_view s) {
        string(s);
        static constexpr char kZeros[8] = {};
        bytes(kZeros, (8 - s.size() % 8) % 8);
    }
    void bytes(const void* data, std::size_t n) { file_.append(static_cast<const char*>(data), n); }

    // The whole file: header, payload, checksum (the writer's buffer, moved out).
    [[nodiscard]] std::string finish();

private:
    ArchiveKind kind_;
    std::string file_;
};

class ArchiveReader {
public:
    // Checks the header, the length and the checksum of `file`, which must hold `kind`;
    // `source` names the file in messages (a path, or "bytes"). Throws ArchiveError.
    ArchiveReader(std::string_view file, ArchiveKind kind, std::string source);

    [[nodiscard]] std::uint32_t version() const { return version_; }

    template <class T>
    [[nodiscard]] T value(const char* field) {
        static_assert(std::is_trivially_copyable_v<T>);
        T v;
        std::memcpy(&v, take(sizeof(T), field), sizeof(T));
        return v;
    }
    // An array written by ArchiveWriter::array, of at most `max_size` elements.
    template <class Vector>
    void array(Vector& v, const char* field, std::uint64_t max_size = UINT64_MAX) {
        using T = typename Vector::value_type;
        const auto n = value<std::uint64_t>(field);
        if (n > max_size || n > (payload_.size() - at_) / sizeof(T))
            fail(std::string(field) + " has " + std::to_string(n) + " elements, more than the file holds or allows");
        v.resize(n);
        if (n) std::memcpy(static_cast<void*>(v.data()), take(n * sizeof(T), field), n * sizeof(T));
    }
    [[nodiscard]] std::string string(const char* field);
    // A blob written by ArchiveWriter::blob, as a view into the file (no copy).
    [[nodiscard]] std::string_view blob(const char* field);
    // Every byte of the payload was read.
    void finish() const;
    // Throws ArchiveError (errors.h): "<source>: corrupt <kind> file: <what>".
    [[noreturn]] void fail(const std::string& what) const;

private:
    const char* take(std::size_t n, const char* field);

    std::string_view payload_;
    std::size_t at_ = 0;
    std::uint32_t version_ = 0;
    ArchiveKind kind_;
    std::string source_;
};

}  // namespace bvhlab
