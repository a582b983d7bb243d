// The files a benchmark shares with its peers (bench/peers/side_by_side.sh): the models it
// times, so that the peer times exactly the same matrices, and its own timings beside the
// peer's. Format (bench/peers/read_matrices.m reads it):
//   model file: the matrices one after another, each as int64 rows, int64 cols, then
//               rows·cols doubles column by column, little endian (Octave's fread order);
//   timings:    one line per case, "CASE<TAB>SECONDS", appended to DIR/modalab.tsv.
#pragma once

#include <Eigen/Dense>
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <initializer_list>
#include <string>

namespace modalab::bench {

// Writes the matrices to `path`; exits 1 naming the file when it cannot be written (a
// benchmark has no caller to hand the error to).
inline void write_matrices(const std::string& path,
                           std::initializer_list<const Eigen::MatrixXd*> matrices) {
  std::FILE* f = std::fopen(path.c_str(), "wb");
  bool ok = f != nullptr;
  for (const Eigen::MatrixXd* m : matrices) {
    if (!ok) break;
    const std::int64_t shape[2] = {m->rows(), m->cols()};
    ok = std::fwrite(shape, sizeof shape, 1, f) == 1 &&
         std::fwrite(m->data(), sizeof(double), size_t(m->size()), f) == size_t(m->size());
  }
  if (f && std::fclose(f) != 0) ok = false;
  if (!ok) {
    std::fprintf(stderr, "cannot write the peer model file %s\n", path.c_str());
    std::exit(1);
  }
}

// Appends "CASE\tSECONDS" to DIR/modalab.tsv (no-op when dir is empty).
inline void record_timing(const std::string& dir, const std::string& name, double seconds) {
  if (dir.empty()) return;
  const std::string path = dir + "/modalab.tsv";
  std::FILE* f = std::fopen(path.c_str(), "a");
  if (!f || std::fprintf(f, "%s\t%.6g\n", name.c_str(), seconds) < 0 || std::fclose(f) != 0) {
    std::fprintf(stderr, "cannot append to %s\n", path.c_str());
    std::exit(1);
  }
}

}  // namespace modalab::bench
