// Real file systems for the fault tests (issue 15): a small tmpfs that can be filled to
// the last byte, and an ext4 image on a loop device mounted errors=remount-ro that can be
// turned read-only live, as the kernel does after a disk error. Root only (the tests run
// as root, as CI does); a mount that fails throws, naming the command.
//
// Each file system is mounted on a bind mount of its directory made shared. Every mount
// here is private, and a test running beside (`ip netns exec` in the netns tests) copies
// the mount table into its new mount namespace: a private copy, which a umount here does
// not reach. The file system then stayed mounted in that namespace, so the repair's e2fsck
// found the device in use (exit 8), or, with `mount -o loop`, the next mount reused the
// still-attached loop device and the kernel handed back the same errored, read-only
// superblock (the flaky read-only-store test: 3 failures in ~40 suites; the image's mount
// count stayed 0 after the "repair"). Under a shared mount point the copies are peers or
// slaves, and the umount propagates to them. The ext4 image keeps one loop device for the
// fixture's life; e2fsck and every mount go through it.
#pragma once

#include <fcntl.h>
#include <sys/wait.h>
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
    ScratchFilesystem fs(dir, {});  // first: a mount that fails is undone by its destructor
    share_mount_point(dir);
    sh("mount -t tmpfs -o size=" + std::to_string(megabytes) + "m modalab-test " + quote(dir));
    return fs;
  }
  // An ext4 file system of `megabytes` in the sparse image `image`, mounted at `dir` on a
  // loop device with errors=remount-ro.
  static ScratchFilesystem ext4(const std::filesystem::path& image,
                                const std::filesystem::path& dir, int megabytes) {
    std::filesystem::create_directories(dir);
    sh("truncate -s " + std::to_string(megabytes) + "M " + quote(image) + " && mkfs.ext4 -q -F " +
       quote(image));
    const std::string device = output("losetup -f --show " + quote(image));
    if (device.rfind("/dev/loop", 0) != 0)
      throw std::runtime_error("failed: losetup -f --show " + image.string() + ": " + device);
    ScratchFilesystem fs(dir, device);  // first: the loop device and the bind mount are
    share_mount_point(dir);             // undone by its destructor if what follows fails
    fs.mount();
    return fs;
  }
  ScratchFilesystem(ScratchFilesystem&& o) noexcept
      : dir_(std::move(o.dir_)), device_(std::move(o.device_)) {
    o.dir_.clear();
    o.device_.clear();
  }
  ~ScratchFilesystem() {
    // The file system, then the shared bind mount under it.
    if (!dir_.empty())
      std::system(
          ("umount -l " + quote(dir_) + " 2>/dev/null; umount -l " + quote(dir_) + " 2>/dev/null")
              .c_str());
    if (!device_.empty()) std::system(("losetup -d " + device_ + " 2>/dev/null").c_str());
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
  // ext4 only: what an operator does then: unmount, e2fsck -y, mount again. Throws unless
  // the file system is writable afterwards (a repair that did not take is the fixture's
  // failure, not the service's).
  void repair() {
    sh("umount " + quote(dir_));
    const int rc = std::system(("e2fsck -fy " + device_ + " >/dev/null 2>&1").c_str());
    if (rc == -1 || !WIFEXITED(rc) || WEXITSTATUS(rc) > 2)  // 1, 2: errors fixed
      throw std::runtime_error("e2fsck -fy " + device_ + " left errors (status " +
                               std::to_string(rc) + ")");
    mount();
    const std::filesystem::path probe = dir_ / ".repair-probe";
    const int fd = ::open(probe.c_str(), O_WRONLY | O_CREAT | O_TRUNC, 0644);
    const bool written = fd >= 0 && ::write(fd, "x", 1) == 1 && ::fsync(fd) == 0;
    if (fd >= 0) ::close(fd);
    std::error_code ignored;
    std::filesystem::remove(probe, ignored);
    if (!written)
      throw std::runtime_error(dir_.string() + " is not writable after the repair: " +
                               output("findmnt -n -o OPTIONS " + quote(dir_)));
  }

 private:
  ScratchFilesystem(std::filesystem::path dir, std::string device)
      : dir_(std::filesystem::canonical(dir)), device_(std::move(device)) {}  // findmnt wants it so
  void mount() { sh("mount -o errors=remount-ro " + device_ + " " + quote(dir_)); }
  static void share_mount_point(const std::filesystem::path& dir) {
    sh("mount --bind " + quote(dir) + " " + quote(dir) + " && mount --make-shared " + quote(dir));
  }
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

  std::filesystem::path dir_;
  std::string device_;  // the image's loop device (ext4); empty for a tmpfs
};

}  // namespace modalab::testing
