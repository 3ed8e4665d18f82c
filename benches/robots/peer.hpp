// The line protocol both peers speak with src/tools/src/bin/bench-robots.rs, and the timing rule
// they share (mk/robot-bench.mk builds them). One command per line on stdin, one answer line on
// stdout, numbers as %.17g so that nothing is lost:
//
//   fk q[n]                  -> p[3] R[9] (row-major) of the tip in the root frame
//   rnea q[n] qd[n] qdd[n]   -> tau[n]
//   fd q[n] qd[n] tau[n]     -> qdd[n]
//   bench rnea|fd N R q[n] qd[n] x[n]
//                            -> the median over R batches of N calls of the batch's thread CPU
//                               time / N, in ns (x = qdd for rnea, tau for fd); the harness asks
//                               R = 1 per round, alternating a batch of ours with one of a peer
//   quit
//
// Every answer starts with "ok" (or "err <message>"). The KDL peer has `ik` too (kdl_peer.cpp).
#pragma once

#include <algorithm>
#include <cstdio>
#include <ctime>
#include <functional>
#include <iostream>
#include <sstream>
#include <string>
#include <vector>

namespace peer {

inline std::vector<double> read(std::istringstream& in, std::size_t k) {
  std::vector<double> v(k);
  for (auto& x : v) in >> x;
  return v;
}

inline void answer(const std::vector<double>& v) {
  std::string s = "ok";
  char buf[40];
  for (double x : v) {
    std::snprintf(buf, sizeof buf, " %.17g", x);
    s += buf;
  }
  std::cout << s << '\n' << std::flush;
}

inline double thread_seconds() {
  timespec t{};
  clock_gettime(CLOCK_THREAD_CPUTIME_ID, &t);
  return t.tv_sec + 1e-9 * t.tv_nsec;
}

// The median over `batches` batches of `calls` calls of `f`, in ns per call. `f` returns a value
// summed into a sink, so that the calls cannot be optimised away.
inline double median_ns(long calls, int batches, const std::function<double()>& f) {
  std::vector<double> per;
  volatile double sink = 0.0;
  for (long i = 0; i < calls / 10 + 1; ++i) sink = sink + f();  // warm-up
  for (int b = 0; b < batches; ++b) {
    double t0 = thread_seconds();
    double s = 0.0;
    for (long i = 0; i < calls; ++i) s += f();
    per.push_back((thread_seconds() - t0) / calls * 1e9);
    sink = sink + s;
  }
  std::sort(per.begin(), per.end());
  return per[per.size() / 2];
}

// Reads commands until "quit" or the end of stdin; `handle(cmd, rest)` answers one and returns
// false for a command it does not know, which is answered "err".
inline void serve(const std::function<bool(const std::string&, std::istringstream&)>& handle) {
  std::string line;
  while (std::getline(std::cin, line)) {
    std::istringstream in(line);
    std::string cmd;
    in >> cmd;
    if (cmd == "quit") break;
    if (!handle(cmd, in)) std::cout << "err unknown command " << cmd << '\n' << std::flush;
  }
}

}  // namespace peer
