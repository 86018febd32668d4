// File helpers shared by every writer: atomic replace and whole-file reads.
#pragma once

#include <string>
#include <string_view>

namespace pinnbake {

// Writes bytes to a temporary file in path's folder and renames it over path, so readers (and a
// pinnbake that fails half-way) see either the old file or the complete new one; the temporary is
// fsynced before the rename, so that holds after a power loss too. Throws Error(io) naming path.
void write_file_atomic(const std::string& path, std::string_view bytes);

// Throws Error(io) naming path.
std::string read_file(const std::string& path);

// True when both paths name the same file, also when neither exists yet (compared canonically).
bool same_file(const std::string& a, const std::string& b);

// Lower-case hex SHA-256 of bytes / of a file's contents (reports name inputs and outputs by it).
std::string sha256_hex(std::string_view bytes);

}  // namespace pinnbake
