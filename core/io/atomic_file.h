// Writing a file so that it is either absent, or the old version, or complete:
// the one implementation every writer of the tree uses (scan.json, frames,
// truth.csv, diagnostics.json, map chunks, Slurm scripts, mosaic pages, point
// clouds).
//
// WriteFileAtomically writes the bytes to a hidden temporary name beside the
// file (".NAME.PID-N.tmp", so concurrent writers never share one), and renames
// it into place. With sync (the default) the file is fsync'ed before the
// rename and its directory after it, so a power cut leaves the old file or the
// new one, never a truncated one, and the new name survives the cut. Without
// sync (a recorder writing thousands of frames) the rename is still atomic,
// and the caller syncs the directory at its own checkpoint (SyncDirectory).
// On any failure the temporary file is removed and the target is untouched.
// Errors name the path and the system's reason with its symbolic name
// ("write: No space left on device (ENOSPC)"), so a log line or a test can
// tell a full disk from an I/O error.
#pragma once

#include <sys/types.h>

#include <filesystem>
#include <string>
#include <string_view>

#include "core/result.h"

namespace combwatch {

struct AtomicWriteOptions {
  bool sync = true;    // fsync the file before the rename and the directory after it
  mode_t mode = 0644;  // of the new file (0755 for a script)
};

Status WriteFileAtomically(const std::filesystem::path& path, std::string_view bytes,
                           const AtomicWriteOptions& options = {});

// The bytes of `from`, written to `to` as WriteFileAtomically does; an error
// names `from` when it cannot be read.
Status CopyFileAtomically(const std::filesystem::path& from, const std::filesystem::path& to,
                          const AtomicWriteOptions& options = {});

// fsync of a directory: makes the renames and creations inside it durable.
Status SyncDirectory(const std::filesystem::path& dir);

// "what: strerror (ENAME)" at `path`: the error of a failed system call.
Error WriteError(const std::filesystem::path& path, const std::string& what, int err);

}  // namespace combwatch
