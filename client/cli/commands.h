// The `relight` command-line tool: its subcommands, global options and exit
// codes (docs/cli.md is the user's description).
//
// Standard output carries only results (the scene id of an upload on its
// last line, tables, CSV on "-o -"); progress, notes and errors go to
// standard error, so scripts can capture one and show the other.
#pragma once

#include <string>
#include <vector>

namespace relight::cli {

// Exit codes, the same for every subcommand.
enum ExitCode : int {
  kExitOk = 0,
  kExitFailed = 1,       // the server refused the request, or the scene FAILED
  kExitUsage = 2,        // bad command line
  kExitLocalFile = 3,    // a local file cannot be read, imported or written
  kExitNotFound = 4,     // unknown scene, emitter group or surface
  kExitUnreachable = 5,  // no server at the address, or a deadline passed
  kExitAuth = 6,         // the server rejected the token (or its absence)
};

// Runs `relight ARGS...` (args excludes the program name) and returns the
// exit code.
int RunCli(const std::vector<std::string>& args);

}  // namespace relight::cli
