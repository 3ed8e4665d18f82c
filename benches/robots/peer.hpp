// The line protocol both peers speak with src/tools/src/bin/bench-robots.rs, and the timing rule
// they share (the Makefile builds them). One command per line on stdin, one answer line on
// stdout, numbers as %.17g so that nothing is lost:
//
//   fk q[n]                  -> p[3] R[9] (row-major) of the tip in the root frame
//   rnea q[n] qd[n] qdd[n]   -> tau[n]
//   fd q[n] qd[n] tau[n]     -> qdd[n]
//   bench rnea|fd N R q[n] qd[n] x[n]
//                            -> the median over R batches of N calls of the batch's thread CPU
//                               time / N, in ns (x = qdd for rnea, tau for fd); the harness asks
//                               R = 1 per round, alternating a batch of ours with one of a peer
//   jac q[n]                 -> p[3] R[9] J[6n] of the peer's FK-and-Jacobian computation (J
//                               column-major, linear rows first, root frame, at the tip)
//   quit
//
// Every answer starts with "ok" (or "err <message>"). The KDL peer has `ik` too (kdl_peer.cpp);
// both hold our robot API in their own process for the timings through the C API (capi.hpp).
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

// `calls / 10 + 1` untimed calls of `f`. `f` returns a value summed into a sink, so that the calls
// cannot be optimised away.
inline void warm_up(long calls, const std::function<double()>& f) {
  volatile double sink = 0.0;
  for (long i = 0; i < calls / 10 + 1; ++i) sink = sink + f();
}

// One timed batch of `calls` calls of `f`, ns per call in the thread's CPU time.
inline double batch_ns(long calls, const std::function<double()>& f) {
  volatile double sink = 0.0;
  double t0 = thread_seconds();
  double s = 0.0;
  for (long i = 0; i < calls; ++i) s += f();
  double t = thread_seconds() - t0;
  sink = sink + s;
  return t / calls * 1e9;
}

// The median over `batches` batches of `calls` calls of `f`, in ns per call, after one warm-up.
inline double median_ns(long calls, int batches, const std::function<double()>& f) {
  std::vector<double> per;
  warm_up(calls, f);
  for (int b = 0; b < batches; ++b) per.push_back(batch_ns(calls, f));
  std::sort(per.begin(), per.end());
  return per[per.size() / 2];
}

// `rounds` rounds in this one process, each a batch of `a` next to a batch of `b` (a first in the
// even rounds, b first in the odd ones), every batch after its own warm-up, as the harness
// alternates the programs: the batches of a, then those of b, 2 `rounds` values in ns per call.
inline std::vector<double> alternate(long calls, int rounds, const std::function<double()>& a,
                                     const std::function<double()>& b) {
  std::vector<double> ta, tb;
  auto one = [&](const std::function<double()>& f) {
    warm_up(calls, f);
    return batch_ns(calls, f);
  };
  for (int r = 0; r < rounds; ++r) {
    if (r % 2 == 0) {
      ta.push_back(one(a));
      tb.push_back(one(b));
    } else {
      tb.push_back(one(b));
      ta.push_back(one(a));
    }
  }
  ta.insert(ta.end(), tb.begin(), tb.end());
  return ta;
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
