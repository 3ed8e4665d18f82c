# Issue 10's robot benchmarks (not tests: they take minutes; tests/python/test_bench_robots.py
# runs a tiny case of the same harness): eka-chain against KDL and Pinocchio's C++ on the Panda
# and the UR5. Included by the top-level Makefile (CARGO, VENV_PY and VENV_STAMP are named there).
#
#   make bench-robots         speed, in one run: RNEA and ABA on the Panda (n = 7) of eka-chain,
#                             KDL (ChainIdSolver_RNE, ChainFdSolver_RNE) and Pinocchio's C++
#                             (rnea, aba), and the EKF step of the Panda pose task with and without
#                             its joint-limit rows; ROBOT_BATCHES rounds of ROBOT_CALLS calls,
#                             each a batch of ours next to one of each peer (the machine's
#                             speed swings within minutes: a ratio is taken of two adjacent
#                             batches), medians in thread CPU time. The table goes into
#                             docs/benchmarks.md ("Real robots", block bench-robots-speed).
#                             In the same run, through the C API: our libekf_allocator.so in
#                             each peer's process, its batches alternated there with the
#                             peer's (FK with the Jacobian, RNEA, ABA; beside the allocator's
#                             step, KDL's wdls velocity IK), and the same computations in Rust
#                             next to C-API batches: block bench-robots-capi, docs/benchmarks.md
#                             only.
#   make bench-robot-quality  ROBOT_TARGETS random reachable targets per robot (Panda pose, UR5
#                             position), the same closed loop for every method of the chain
#                             allocator and for KDL's ChainIkSolverVel_pinv and _wdls; the tables
#                             into docs/benchmarks.md (block bench-robots-quality). ~7 min.
#   make bench-ik             position IK on TRAC-IK's protocol: IK_POSES random poses per robot
#                             (FK of q* uniform in the limits), pose task on both robots, seeds
#                             at the limits' midpoints, tolerance 1e-5, 5 ms wall clock per pose:
#                             our allocator iterated kinematically (eka_chain::ik) and KDL's
#                             ChainIkSolverPos_NR_JL in the KDL peer, alternated in batches; the
#                             table into docs/benchmarks.md (block bench-ik). ~3 min.
#   make robot-bench-peers    only build the two C++ peers into target/robot-bench/
#
# Both first check that each peer computes our chain: FK, RNEA and forward dynamics at random
# states, the largest differences printed, the run stopped above 1e-9 (bench-robots also checks
# our C API in each peer's process: FK, Jacobian, RNEA, forward dynamics, and a step). KDL has no URDF reader
# without ROS: bench-robots writes the chain it read (out/kdl-chain-<Name>.txt, KDL's segment
# convention; benches/robots/kdl_peer.cpp says how) and the KDL peer builds its KDL::Chain from
# that. The Pinocchio peer reads the URDF itself (the wheel's urdfdom) and locks the joints
# outside the chain at 0.
#
# The robots: PANDA_URDF/PANDA_TIP (pose task) and UR5_URDF/UR5_TIP (position task), by default
# the two that `make fmus` ships (packaging/robots/, mk/robots.mk); example-robot-data's are in
# the venv under $(ROBOTS_DIR) (e.g. PANDA_URDF=$(ROBOTS_DIR)/panda_description/urdf/panda.urdf
# PANDA_TIP=panda_hand).
#
# The Debian packages they need are installed when missing (KDL, Eigen, urdfdom's headers).
# Both peers are built as CMake's `Release` build type builds them (-O3 -DNDEBUG), the build
# their users run: without NDEBUG Eigen's and Pinocchio's assertions stay on, and Pinocchio's ABA
# (compiled into the peer from the headers; its RNEA is the wheel's precompiled one) took twice
# as long at -O2. A change of ROBOT_CXXFLAGS rebuilds them (the stamp $(ROBOT_BENCH_DIR)/cxxflags).
# Pinocchio compiles against the wheel's own headers and libraries (cmeel.prefix in the venv)
# with the compile definitions its CMake config exports, read from that file here, and without
# -march=native: Eigen's alignment must match the wheel's build.

ROBOT_BENCH_DIR  := target/robot-bench
KDL_PEER         := $(ROBOT_BENCH_DIR)/kdl_peer
PIN_PEER         := $(ROBOT_BENCH_DIR)/pin_peer
ROBOT_DEBS       := liborocos-kdl-dev libeigen3-dev liburdfdom-headers-dev
ROBOT_CXXFLAGS   ?= -std=c++17 -O3 -DNDEBUG -Wall -Wextra
ROBOT_FLAGS_STAMP := $(ROBOT_BENCH_DIR)/cxxflags
CMEEL             = $$($(VENV_PY) -c 'import sysconfig; print(sysconfig.get_paths()["purelib"])')/cmeel.prefix
ROBOTS_DIR        = $(CMEEL)/share/example-robot-data/robots
PANDA_URDF       ?= packaging/robots/panda.urdf
PANDA_TIP        ?= panda_hand_tcp
UR5_URDF         ?= packaging/robots/ur5.urdf
UR5_TIP          ?= tool0
ROBOT_TARGETS    ?= 50
IK_POSES         ?= 10000
ROBOT_CALLS      ?= 20000
ROBOT_BATCHES    ?= 15
ROBOT_BENCH_ARGS ?=
BENCH_ROBOTS     := $(CARGO) run --quiet --release -p eka-tools --bin bench-robots --
ROBOT_LIST        = --robot "Panda=$(PANDA_URDF):$(PANDA_TIP):pose" \
                    --robot "UR5=$(UR5_URDF):$(UR5_TIP):position"

.PHONY: bench-robots bench-robot-quality bench-ik robot-bench-peers robot-bench-debs robot-bench-flags

# The flags of the last build, rewritten (and so the peers rebuilt) only when they change.
$(ROBOT_FLAGS_STAMP): robot-bench-flags
	@mkdir -p $(dir $@)
	@echo '$(ROBOT_CXXFLAGS)' | cmp -s - $@ || echo '$(ROBOT_CXXFLAGS)' > $@

robot-bench-debs:
	@missing=; for p in $(ROBOT_DEBS); do \
	  dpkg-query -W -f='$${Status}' $$p 2>/dev/null | grep -q 'install ok installed' || missing="$$missing $$p"; \
	done; \
	if [ -n "$$missing" ]; then \
	  echo "installing$$missing"; \
	  apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq $$missing; \
	fi

# Both peers hold our library too (benches/robots/capi.hpp: the timings through the C API, in the
# peer's own process), linked as a C program links it (NATIVE_LDFLAGS: -lekf_allocator, the
# rpath to target/release); `lib` (order-only) builds it first, and a rebuilt .so needs no relink.
PEER_DEPS := benches/robots/peer.hpp benches/robots/capi.hpp include/ekf_allocator.h $(ROBOT_FLAGS_STAMP)

$(KDL_PEER): benches/robots/kdl_peer.cpp $(PEER_DEPS) | robot-bench-debs lib
	@mkdir -p $(dir $@)
	$(CXX) $(ROBOT_CXXFLAGS) -Iinclude -I/usr/include/eigen3 -o $@ $< -lorocos-kdl $(NATIVE_LDFLAGS)

# The definitions of the targets pinocchio_headers, pinocchio_default and pinocchio_parsers in the
# wheel's pinocchioTargets.cmake (generator expressions dropped). About 3 minutes to compile.
$(PIN_PEER): benches/robots/pin_peer.cpp $(PEER_DEPS) $(VENV_STAMP) | robot-bench-debs lib
	@mkdir -p $(dir $@)
	@prefix=$(CMEEL); cfg=$$prefix/lib/cmake/pinocchio/pinocchioTargets.cmake; \
	  test -f $$cfg || { echo "$$cfg: no Pinocchio CMake config (the pin wheel of requirements.txt)" >&2; exit 1; }; \
	  defs=$$(sed -n '/^add_library(pinocchio::pinocchio_\(headers\|default\|parsers\) /,/^)/s/.*INTERFACE_COMPILE_DEFINITIONS "\(.*\)"/\1/p' $$cfg \
	    | tr ';' '\n' | grep -v '^\\\?\$$<' | grep . | sort -u | sed 's/^/-D/' | tr '\n' ' '); \
	  echo "$(CXX) $(ROBOT_CXXFLAGS) $$defs -I$$prefix/include ... -o $@"; \
	  $(CXX) $(ROBOT_CXXFLAGS) $$defs -Iinclude -isystem $$prefix/include -I/usr/include/eigen3 -o $@ $< \
	    -L$$prefix/lib -Wl,-rpath,$$(realpath $$prefix/lib) \
	    -lpinocchio_parsers -lpinocchio_default -lboost_filesystem -lboost_serialization $(NATIVE_LDFLAGS)

robot-bench-peers: $(KDL_PEER) $(PIN_PEER)

bench-robots: $(KDL_PEER) $(PIN_PEER)
	$(BENCH_ROBOTS) --speed $(ROBOT_LIST) --kdl-peer $(KDL_PEER) --pin-peer $(PIN_PEER) \
	  --peer-cxxflags '$(ROBOT_CXXFLAGS)' --calls $(ROBOT_CALLS) --batches $(ROBOT_BATCHES) --markdown docs/benchmarks.md --markdown README.md $(ROBOT_BENCH_ARGS)

bench-robot-quality: $(KDL_PEER)
	$(BENCH_ROBOTS) --quality $(ROBOT_LIST) --kdl-peer $(KDL_PEER) --targets $(ROBOT_TARGETS) \
	  --markdown docs/benchmarks.md --markdown README.md $(ROBOT_BENCH_ARGS)

# TRAC-IK's UR5 test is a pose task: both robots take the pose here (the shipped UR5 FMU and
# bench-robot-quality use the position task).
bench-ik: $(KDL_PEER)
	$(BENCH_ROBOTS) --ik --robot "Panda=$(PANDA_URDF):$(PANDA_TIP):pose" \
	  --robot "UR5=$(UR5_URDF):$(UR5_TIP):pose" --kdl-peer $(KDL_PEER) --poses $(IK_POSES) \
	  --markdown docs/benchmarks.md $(ROBOT_BENCH_ARGS)
