// check_plugin in a child process: a crash in a plugin becomes a failed check, not a dead kit.
#include "conform.hpp"

#include <fmt/format.h>

#include <sys/wait.h>
#include <unistd.h>

#include <cerrno>
#include <csignal>
#include <string>

namespace usph::engine::conform {
namespace {

// The child talks to the parent in records ending in '\0', tagged by their first byte:
// 'a' what runs now, 'c' the fatal signal (three digits), 'r' the report as JSON. Activities
// go out as they start, so the parent knows what ran even when a sanitizer ends the child
// before the signal handler can say anything.
int report_fd = -1;

void send(char tag, const char* text, std::size_t size) {
  if (report_fd < 0) return;
  [[maybe_unused]] ssize_t written = write(report_fd, &tag, 1);
  for (std::size_t done = 0; done < size;) {
    const ssize_t n = write(report_fd, text + done, size - done);
    if (n <= 0) break;
    done += static_cast<std::size_t>(n);
  }
  written = write(report_fd, "", 1);
}

// In the child: tell the parent which signal, then die of it. Async-signal-safe: write only.
void on_fatal_signal(int signal) {
  char number[3];
  for (int n = 0, s = signal; n < 3; ++n, s /= 10) number[2 - n] = static_cast<char>('0' + s % 10);
  send('c', number, 3);
  std::signal(signal, SIG_DFL);
  std::raise(signal);
}

constexpr int kFatalSignals[] = {SIGSEGV, SIGBUS, SIGFPE, SIGILL, SIGABRT};

[[noreturn]] void run_child(int fd, const std::filesystem::path& file, const Options& options) {
  report_fd = fd;
  for (int s : kFatalSignals) std::signal(s, on_fatal_signal);
  std::string out;
  int status = 0;
  try {
    out = check_plugin(file, options).json().dump();
  } catch (const std::exception& e) {
    out = nlohmann::json{{"error", e.what()}}.dump();
    status = 2;
  }
  send('r', out.data(), out.size());
  _exit(status);  // no atexit handlers or static destructors of the parent's copy
}

std::string signal_name(int signal) {
  switch (signal) {
    case SIGSEGV: return "SIGSEGV (invalid memory access)";
    case SIGBUS: return "SIGBUS (bus error)";
    case SIGFPE: return "SIGFPE (arithmetic exception)";
    case SIGILL: return "SIGILL (illegal instruction)";
    case SIGABRT: return "SIGABRT (abort)";
  }
  return fmt::format("signal {}", signal);
}

// Every check skipped but robustness.no_crash, which fails with `why`.
Report crash_report(const std::filesystem::path& file, const std::string& why) {
  Report report;
  report.file = file;
  for (const CheckInfo& c : checks())
    report.results.push_back({c.name, "", std::string(c.name) == "robustness.no_crash" ? Status::fail : Status::skip,
                              std::string(c.name) == "robustness.no_crash" ? why : "not reported: the plugin crashed the kit's process"});
  return report;
}

}  // namespace

void note_activity(const std::string& what) { send('a', what.data(), what.size()); }

Report check_plugin_in_child(const std::filesystem::path& file, const Options& options) {
  int fds[2];
  if (pipe(fds) != 0) return check_plugin(file, options);  // no isolation rather than no check
  const pid_t child = fork();
  if (child < 0) {
    close(fds[0]), close(fds[1]);
    return check_plugin(file, options);
  }
  if (child == 0) {
    close(fds[0]);
    run_child(fds[1], file, options);
  }
  close(fds[1]);
  std::string out;
  char buffer[1 << 16];
  for (ssize_t n; (n = read(fds[0], buffer, sizeof(buffer))) != 0;) {
    if (n < 0) {
      if (errno == EINTR) continue;
      break;
    }
    out.append(buffer, static_cast<std::size_t>(n));
  }
  close(fds[0]);
  int status = 0;
  while (waitpid(child, &status, 0) < 0 && errno == EINTR) {}

  std::string activity = "the start of the checks", report;
  int fatal = WIFSIGNALED(status) ? WTERMSIG(status) : 0;
  for (std::size_t at = 0; at < out.size();) {
    std::size_t end = out.find('\0', at);
    if (end == std::string::npos) end = out.size();  // cut short
    const std::string record = out.substr(at + 1, end - at - 1);
    if (out[at] == 'a') activity = record;
    else if (out[at] == 'c' && record.size() == 3) fatal = std::stoi(record);
    else if (out[at] == 'r') report = record;
    at = end + 1;
  }
  if (report.empty() || fatal || !WIFEXITED(status) || (WEXITSTATUS(status) != 0 && WEXITSTATUS(status) != 2)) {
    const std::string how = fatal ? signal_name(fatal)
                                   : fmt::format("exit status {} without a report (a sanitizer's report on stderr?)",
                                                 WIFEXITED(status) ? WEXITSTATUS(status) : -1);
    return crash_report(file, fmt::format("the plugin crashed the kit's process: {} while running {}", how, activity));
  }
  const nlohmann::json j = nlohmann::json::parse(report, nullptr, false);
  if (j.is_discarded()) return crash_report(file, "the kit's process ended without a readable report");
  if (j.contains("error")) throw std::invalid_argument(j.at("error").get<std::string>());
  return Report::from_json(j);
}

}  // namespace usph::engine::conform
