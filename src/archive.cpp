#include "bvhlab/archive.h"

#include <bit>

namespace bvhlab {

static_assert(std::endian::native == std::endian::little, "saved files are little-endian");

namespace {

// "BVHLAB", then bytes that text-mode transfers and truncating tools alter.
constexpr char kMagic[8] = {'B', 'V', 'H', 'L', 'A', 'B', '\x1a', '\n'};
constexpr std::size_t kHeader = sizeof(kMagic) + 4 + 4 + 8;
constexpr std::size_t kTrailer = 8;

template <class T>
T read_at(std::string_view s, std::size_t at) {
    T v;
    std::memcpy(&v, s.data() + at, sizeof(T));
    return v;
}

}  // namespace

const char* archive_kind_name(ArchiveKind kind) {
    switch (kind) {
        case ArchiveKind::triangle_bvh: return "BVH";
        case ArchiveKind::scene: return "scene";
        case ArchiveKind::python: return "saved";
    }
    return "unknown";
}

std::uint64_t checksum(std::string_view bytes) {
    constexpr std::uint64_t kBasis = 0xcbf29ce484222325ull, kPrime = 0x100000001b3ull;
    std::uint64_t lane[4] = {kBasis, kBasis ^ 1, kBasis ^ 2, kBasis ^ 3};
    const std::size_t words = bytes.size() / 8;
    for (std::size_t i = 0; i < words; ++i) {
        std::uint64_t& h = lane[i % 4];
        h = (h ^ read_at<std::uint64_t>(bytes, 8 * i)) * kPrime;
    }
    std::uint64_t h = kBasis ^ bytes.size();
    for (std::size_t i = 8 * words; i < bytes.size(); ++i) h = (h ^ std::uint8_t(bytes[i])) * kPrime;
    for (const std::uint64_t l : lane) h = (h ^ l) * kPrime;
    return h;
}

ArchiveWriter::ArchiveWriter(ArchiveKind kind) : kind_(kind), file_(kHeader, '\0') {}

std::string ArchiveWriter::finish() {
    const std::uint64_t size = file_.size() - kHeader;
    const std::uint32_t version = kArchiveVersion, kind = std::uint32_t(kind_);
    std::memcpy(file_.data(), kMagic, sizeof(kMagic));
    std::memcpy(file_.data() + 8, &version, 4);
    std::memcpy(file_.data() + 12, &kind, 4);
    std::memcpy(file_.data() + 16, &size, 8);
    const std::uint64_t sum = checksum(std::string_view(file_).substr(kHeader));
    file_.append(reinterpret_cast<const char*>(&sum), sizeof(sum));
    return std::move(file_);
}

ArchiveReader::ArchiveReader(std::string_view file, ArchiveKind kind, std::string source)
    : kind_(kind), source_(std::move(source)) {
    const std::string what = std::string(archive_kind_name(kind)) + " file";
    const auto refuse = [&](const std::string& why) { throw ArchiveError(source_ + ": not a bvhlab " + what + ": " + why); };
    if (file.size() < sizeof(kMagic) || std::memcmp(file.data(), kMagic, sizeof(kMagic)) != 0)
        refuse("it does not start with bvhlab's signature");
    if (file.size() < kHeader + kTrailer)
        refuse("it is truncated (" + std::to_string(file.size()) + " bytes, shorter than a header)");
    version_ = read_at<std::uint32_t>(file, 8);
    if (version_ > kArchiveVersion)
        throw ArchiveError(source_ + ": written in format version " + std::to_string(version_) +
                           " by a newer bvhlab; this one reads versions " +
                           std::to_string(kOldestReadableArchiveVersion) + " to " + std::to_string(kArchiveVersion));
    if (version_ < kOldestReadableArchiveVersion)
        throw ArchiveError(source_ + ": format version " + std::to_string(version_) +
                           " is no longer read (this bvhlab reads versions " +
                           std::to_string(kOldestReadableArchiveVersion) + " to " + std::to_string(kArchiveVersion) +
                           "): save it again with the bvhlab that wrote it, or rebuild");
    const auto held = ArchiveKind(read_at<std::uint32_t>(file, 12));
    if (held != kind)
        refuse(std::string("it holds a ") + archive_kind_name(held) + " file" +
               (archive_kind_name(held) == std::string("unknown") ? " (kind " + std::to_string(std::uint32_t(held)) + ")"
                                                                  : ""));
    const auto size = read_at<std::uint64_t>(file, 16);
    if (size != file.size() - kHeader - kTrailer)
        throw ArchiveError(source_ + ": corrupt " + what + ": " + std::to_string(size) + " bytes announced, " +
                           std::to_string(file.size() - kHeader - kTrailer) + " present (truncated or appended to)");
    payload_ = file.substr(kHeader, size);
    if (checksum(payload_) != read_at<std::uint64_t>(file, kHeader + size))
        throw ArchiveError(source_ + ": corrupt " + what + ": the checksum does not match its contents");
}

const char* ArchiveReader::take(std::size_t n, const char* field) {
    if (n > payload_.size() - at_) fail(std::string("it ends inside ") + field);
    const char* p = payload_.data() + at_;
    at_ += n;
    return p;
}

std::string ArchiveReader::string(const char* field) {
    const auto n = value<std::uint64_t>(field);
    if (n > payload_.size() - at_) fail(std::string("it ends inside ") + field);
    return std::string(take(n, field), n);
}

std::string_view ArchiveReader::blob(const char* field) {
    const auto n = value<std::uint64_t>(field);
    if (n > payload_.size() - at_) fail(std::string("it ends inside ") + field);
    const std::string_view view(take(n, field), n);
    (void)take((8 - n % 8) % 8, field);
    return view;
}

void ArchiveReader::finish() const {
    if (at_ != payload_.size())
        fail(std::to_string(payload_.size() - at_) + " bytes follow the last field");
}

void ArchiveReader::fail(const std::string& what) const {
    throw ArchiveError(source_ + ": corrupt " + archive_kind_name(kind_) + " file: " + what);
}

}  // namespace bvhlab
