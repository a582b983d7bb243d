// Real file systems for the fault tests (issue 15): a small tmpfs that can be filled to
// the last byte, and an ext4 image on a loop device mounted errors=remount-ro that can be
// turned read-only live, as the kernel does after a disk error. Root only (the tests run
// as root, as CI does); a mount that fails throws, naming the command.
#pragma once

#include <fcntl.h>
#include <unistd.h>

#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <stdexcept>
#include <string>

namespace modalab::testing {

class ScratchFilesystem {
 public:
  // A tmpfs of `megabytes` at `dir` (created).
  static ScratchFilesystem tmpfs(const std::filesystem::path& dir, int megabytes) {
    std::filesystem::create_directories(dir);
    sh("mount -t tmpfs -o size=" + std::to_string(megabytes) + "m modalab-test " + quote(dir));
    return ScratchFilesystem(dir, {});
  }
  // An ext4 file system of `megabytes` in the sparse image `image`, mounted at `dir` on a
  // loop device with errors=remount-ro.
  static ScratchFilesystem ext4(const std::filesystem::path& image,
                                const std::filesystem::path& dir, int megabytes) {
    std::filesystem::create_directories(dir);
    sh("truncate -s " + std::to_string(megabytes) + "M " + quote(image) + " && mkfs.ext4 -q -F " +
       quote(image));
    ScratchFilesystem fs(dir, image);
    fs.mount();
    return fs;
  }
  ScratchFilesystem(ScratchFilesystem&& o) noexcept
      : dir_(std::move(o.dir_)), image_(std::move(o.image_)) {
    o.dir_.clear();
  }
  ~ScratchFilesystem() {
    if (!dir_.empty()) std::system(("umount -l " + quote(dir_) + " 2>/dev/null").c_str());
  }

  const std::filesystem::path& dir() const { return dir_; }
  uint64_t free_bytes() const { return std::filesystem::space(dir_).available; }

  // Fills the file system to its last byte with the file `name`: writes until ENOSPC.
  void fill(const std::string& name = "filler") const {
    const int fd = ::open((dir_ / name).c_str(), O_WRONLY | O_CREAT | O_APPEND, 0644);
    if (fd < 0) throw std::runtime_error("cannot create " + (dir_ / name).string());
    static char chunk[1 << 16] = {1};
    for (size_t n = sizeof chunk; n >= 1;) {
      if (::write(fd, chunk, n) < 0) n /= 2;  // ENOSPC: top up with smaller pieces
    }
    ::close(fd);
  }
  void unfill(const std::string& name = "filler") const { std::filesystem::remove(dir_ / name); }

  // ext4 only: the kernel's reaction to a disk error, live (sysfs trigger_fs_error): the
  // file system turns read-only under every open file and stays so until it is unmounted.
  void fail_read_only() const {
    const std::string dev =
        std::filesystem::path(output("findmnt -n -o SOURCE " + quote(dir_))).filename();
    std::ofstream("/sys/fs/ext4/" + dev + "/trigger_fs_error") << "1\n";
    const std::string options = "," + output("findmnt -n -o OPTIONS " + quote(dir_)) + ",";
    if (options.find(",ro,") == std::string::npos &&
        options.find(",emergency_ro,") == std::string::npos)
      throw std::runtime_error(dir_.string() + " (" + dev + ") did not turn read-only: " + options);
  }
  // ext4 only: what an operator does then: unmount, e2fsck -y, mount again.
  void repair() {
    sh("umount " + quote(dir_));
    std::system(("e2fsck -fy " + quote(image_) + " >/dev/null 2>&1").c_str());  // 1: errors fixed
    mount();
  }

 private:
  ScratchFilesystem(std::filesystem::path dir, std::filesystem::path image)
      : dir_(std::filesystem::canonical(dir)), image_(std::move(image)) {}  // findmnt wants it so
  void mount() { sh("mount -o loop,errors=remount-ro " + quote(image_) + " " + quote(dir_)); }
  static std::string quote(const std::filesystem::path& p) { return "'" + p.string() + "'"; }
  static void sh(const std::string& command) {
    if (std::system(command.c_str()) != 0) throw std::runtime_error("failed: " + command);
  }
  static std::string output(const std::string& command) {
    std::string out;
    if (FILE* f = ::popen(command.c_str(), "r")) {
      char buf[512];
      while (fgets(buf, sizeof buf, f)) out += buf;
      ::pclose(f);
    }
    while (!out.empty() && (out.back() == '\n' || out.back() == ' ')) out.pop_back();
    return out;
  }

  std::filesystem::path dir_, image_;
};

}  // namespace modalab::testing
