#include "io/compression.h"

#include <zlib.h>

#include <algorithm>
#include <climits>

#include "core/error.h"

namespace voxray::io {

namespace {

// Owns a z_stream so that every exit path calls inflateEnd.
class Inflater {
 public:
  explicit Inflater(const std::string& path) : path_(path) {
    // 15 window bits + 32: accept both zlib and gzip headers.
    if (inflateInit2(&stream_, 15 + 32) != Z_OK) throw fileError(path_, "cannot initialise zlib");
  }
  ~Inflater() { inflateEnd(&stream_); }
  Inflater(const Inflater&) = delete;
  Inflater& operator=(const Inflater&) = delete;

  z_stream& stream() { return stream_; }

  [[noreturn]] void fail(int code) const {
    std::string reason = stream_.msg ? stream_.msg : zError(code);
    throw fileError(path_, "corrupt compressed data (zlib: " + reason + ")");
  }

 private:
  std::string path_;
  z_stream stream_{};
};

// zlib counts in uInt; feed it at most this many bytes per call.
constexpr std::size_t kChunk = std::size_t(1) << 30;

bool startsLikeGzip(const unsigned char* p, std::size_t n) { return n >= 2 && p[0] == 0x1f && p[1] == 0x8b; }

}  // namespace

std::vector<std::byte> inflateExact(std::span<const std::byte> compressed, std::size_t expectedBytes,
                                    const std::string& path) {
  std::vector<std::byte> out(expectedBytes);
  Inflater inflater(path);
  z_stream& z = inflater.stream();
  const auto* in = reinterpret_cast<const unsigned char*>(compressed.data());
  std::size_t inLeft = compressed.size();
  std::size_t produced = 0;
  bool streamEnded = false;
  // Hands zlib the next chunk once it has used up the last; false when none is left.
  auto refill = [&] {
    if (z.avail_in > 0) return true;
    if (inLeft == 0) return false;
    std::size_t take = std::min(inLeft, kChunk);
    z.next_in = const_cast<unsigned char*>(in);
    z.avail_in = uInt(take);
    in += take;
    inLeft -= take;
    return true;
  };

  while (produced < expectedBytes) {
    if (!refill()) break;
    std::size_t room = std::min(expectedBytes - produced, kChunk);
    z.next_out = reinterpret_cast<unsigned char*>(out.data() + produced);
    z.avail_out = uInt(room);
    int code = inflate(&z, Z_NO_FLUSH);
    produced += room - z.avail_out;
    if (code == Z_STREAM_END) {
      // Another gzip member may follow (as `cat a.gz b.gz` makes); otherwise we are done.
      if (refill() && startsLikeGzip(z.next_in, z.avail_in)) {
        if (inflateReset(&z) != Z_OK) inflater.fail(Z_STREAM_ERROR);
        continue;
      }
      streamEnded = true;
      break;
    }
    if (code == Z_BUF_ERROR && z.avail_in == 0 && inLeft == 0) break;  // input ran out
    if (code != Z_OK && code != Z_BUF_ERROR) inflater.fail(code);
  }

  if (produced < expectedBytes)
    throw fileError(path, "truncated: the compressed data holds " + std::to_string(produced) +
                              " bytes, the header declares " + std::to_string(expectedBytes));
  if (!streamEnded) {
    // The buffer is full: look one byte further (into scratch space) to tell a stream that
    // ends here from one that holds more than the header declares.
    unsigned char scratch = 0;
    while (refill()) {
      z.next_out = &scratch;
      z.avail_out = 1;
      int code = inflate(&z, Z_NO_FLUSH);
      if (z.avail_out == 0)
        throw fileError(path, "the compressed data holds more than the " + std::to_string(expectedBytes) +
                                  " bytes the header declares; the header and the data disagree");
      if (code == Z_STREAM_END) break;
      if (code != Z_OK && code != Z_BUF_ERROR) inflater.fail(code);
    }
  }
  return out;
}

}  // namespace voxray::io
