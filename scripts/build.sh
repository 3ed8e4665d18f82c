#!/usr/bin/env bash
# The Makefile's longer recipes, one subcommand each: `scripts/build.sh <command> [args]`, most
# named as the make target whose recipe they are. make gives each what it needs as arguments, and
# the tools in the environment (CARGO, VENV_PY, VALGRIND; CC, CXX, CFLAGS when a user sets them,
# else make's defaults, below). Commands are printed as they run, as make prints its own.
set -euo pipefail
cd "$(dirname "$0")/.."
CARGO=${CARGO:-cargo} CC=${CC:-gcc} CXX=${CXX:-g++} CFLAGS=${CFLAGS:--std=c99 -O1 -g}
VENV_PY=${VENV_PY:-.venv/bin/python}

# What a user may set (`make <target> VAR=value`: make puts its command line's variables in the
# environment), and the defaults. Set but empty counts as set, as make's ?= has it.
: "${PREFIX=/usr/local}" "${DESTDIR=}"          # install, uninstall
: "${LIBDIR=$PREFIX/lib}" "${INCLUDEDIR=$PREFIX/include}"
: "${SCENARIO_TOL=1e-12}"                         # test-win64: the tip of the win64 run to the Linux one's
# test-aarch64: the single FMUs' runs and the loops' tip paths to AARCH64_TOL of their largest
# value; every value of the loops' rows (q, qd, y, tau) to AARCH64_LOOP_TOL: over the paper's 62 s
# from a singular start the two processors' runs part in the last bit at step 17 and the
# difference grows to 1e-10 N.m in tau while the tip stays within 4.4e-13 m (docs/fmi3.md).
: "${AARCH64_TOL=1e-12}" "${AARCH64_LOOP_TOL=1e-9}"
: "${LEAK_CYCLES=10000}" "${MEMCHECK_FUZZ=2000}"  # memcheck-robust
: "${BENCH_STEP_STEPS=200000}" "${BENCH_STEP_RUNS=3}" "${QUALITY_CASES=10000}" "${QUALITY_ARGS=}"
# bench-robots, bench-robot-quality, bench-ik: the robots (the shipped ones; example-robot-data's
# are in the venv's cmeel.prefix/share/example-robot-data/robots), and the runs' sizes.
: "${PANDA_URDF=packaging/robots/panda.urdf}" "${PANDA_TIP=panda_hand_tcp}"
: "${UR5_URDF=packaging/robots/ur5.urdf}" "${UR5_TIP=tool0}"
: "${ROBOT_CALLS=20000}" "${ROBOT_BATCHES=15}" "${ROBOT_TARGETS=50}" "${IK_POSES=10000}" "${ROBOT_BENCH_ARGS=}"
# test-importers: the fetched source folders (docs/fmus.md), built niced under target/importers/.
: "${FMUSIM_SRC=}" "${OMSIMULATOR_SRC=}" "${IMPORTERS_JOBS=2}" "${IMPORTERS_NICE=nice -n 15}"
read -ra VALGRIND <<< "${VALGRIND:-valgrind -q --error-exitcode=9}"
read -ra CFLAGS_ <<< "$CFLAGS"
WARN=(-Wall -Wextra -Werror -pedantic)

run() { echo "$*"; "$@"; }
fail() { echo "$*" >&2; exit 1; }

# Debian's packages, each installed only when missing (apt-get as root, else through sudo).
apt_install() {
  local sudo=; [ "$(id -u)" = 0 ] || sudo=sudo
  $sudo apt-get update -qq && DEBIAN_FRONTEND=noninteractive DEBCONF_NOWARNINGS=yes \
    $sudo apt-get install -y -qq ${APT_NO_RECOMMENDS:+--no-install-recommends} "$@"
}
cmd_debs() {
  local p missing=()
  for p in "$@"; do
    dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q 'install ok installed' || missing+=("$p")
  done
  [ ${#missing[@]} = 0 ] || { echo "installing ${missing[*]}"; apt_install "${missing[@]}"; }
}
# need COMMAND PACKAGE [HINT]: PACKAGE from Debian when COMMAND is missing.
cmd_need() {
  command -v "$1" >/dev/null 2>&1 && return
  echo "$1 is missing: installing $2"
  apt_install "$2" || fail "cannot install $2: install it${3:+, or $3}"
}
# The Debian tools behind the Makefile's targets of the same names.
cmd_debian() {
  case $1 in
    valgrind-installed) cmd_need valgrind valgrind ;;
    pkg-config-tool) cmd_need pkg-config pkg-config ;;
    cmake-installed) cmd_need cmake cmake ;;
    mingw) cmd_need x86_64-w64-mingw32-gcc gcc-mingw-w64-x86-64-win32 'leave Windows out with PLATFORMS=linux64' ;;
    aarch64-tools) cmd_need aarch64-linux-gnu-gcc gcc-aarch64-linux-gnu; cmd_need qemu-aarch64 qemu-user ;;
    libclang) APT_NO_RECOMMENDS=1 cmd_debs libclang1-14 libclang-common-14-dev ;;
    robot-bench-debs) cmd_debs liborocos-kdl-dev libeigen3-dev liburdfdom-headers-dev ;;
    importers-apt) cmd_debs cmake make g++ pkg-config libsundials-dev libxml2-dev zlib1g-dev libminizip-dev ;;
    *) fail "debian: no tools for $1" ;;
  esac
}
cmd_rust_target() {
  rustup target list --installed | grep -qx "$1" || run rustup target add "$1"
}

# python-check PYTHON MIN GOALS...: nothing when PYTHON can make the venv, else the one line
# that make stops with. venv-stale PYTHON VENV: why VENV must be made again, or nothing.
PY_ID='import sys; print(sys.base_prefix, "%d.%d.%d" % sys.version_info[:3])'
cmd_python_check() {
  local py=$1 min=$2; shift 2
  local id ok; id=$("$py" -c "$PY_ID" 2>/dev/null) || id=
  ok=$("$py" -c "import sys, ensurepip; print(sys.version_info >= (${min/./,},))" 2>/dev/null) || ok=
  if [ -z "$id" ]; then
    echo "PYTHON=$py does not run: Python >= $min is needed; name one with \`make $* PYTHON=python3.11\`"
  elif [ "$ok" != True ]; then
    [ -n "$ok" ] || ok=" without ensurepip (Debian: apt-get install python3-venv)"
    echo "PYTHON=$py is Python ${id##* }${ok#False};" \
      "the pins of requirements.txt need CPython >= $min: run \`make $* PYTHON=python3.11\` (or newer)"
  fi
}
cmd_venv_stale() {
  [ -e "$2" ] || return 0
  local id venv; id=$("$1" -c "$PY_ID" 2>/dev/null) || id=
  venv=$("$2/bin/python" -c "$PY_ID" 2>/dev/null) || venv=
  [ -n "$venv" ] && [ "$venv" = "$id" ] && return
  echo "$2 was made from another Python (${venv:-none that runs}); making it again from $id"
}

# The FMI headers (2.0 and 3.0) that the fmpy of requirements.txt ships in the venv.
cmd_fmi_headers() {
  echo "$("$VENV_PY" -c 'import fmpy, os; print(os.path.dirname(fmpy.__file__))')/c-code"
}

# old-header older|first IN OUT: include/ekf_allocator.h as a program built against an older
# release saw it. older: EkaConfig without its last field (exactly one line deleted); first, the
# 0.1 header: eka_config_default without its size (exactly one line changed).
cmd_old_header() {
  local decl='enum EkaStatus eka_config_default(struct EkaConfig *out'
  mkdir -p "$(dirname "$3")"
  if [ "$1" = older ]; then
    sed '/^typedef struct EkaConfig {$/,/^} EkaConfig;$/{/^  double gradient_gain;$/d}' "$2" > "$3"
    [ $(( $(wc -l < "$2") - $(wc -l < "$3") )) -eq 1 ] && return
    rm -f "$3"; fail "$3: expected to delete exactly the line 'double gradient_gain;'"
  fi
  sed "s/^${decl/\*/\\*}, size_t size);\$/$decl);/" "$2" > "$3"
  [ "$(diff "$2" "$3" | grep -c '^>')" -eq 1 ] && return
  rm -f "$3"; fail "$3: expected to change exactly the declaration of eka_config_default"
}
# header: include/ekf_allocator.h as cbindgen (build.rs) wrote it in the newest debug build.
cmd_header() {
  run $CARGO build --lib
  run cp "$(ls -t target/debug/build/ekf_allocator-*/out/ekf_allocator.h | head -1)" include/ekf_allocator.h
}
# first-header-driver OUT SRC STUB: the 0.1 program, linked against a stand-in library of the
# 0.1 soname (STUB) built beside it.
cmd_first_header_driver() {
  local dir; dir=$(dirname "$1")
  run $CC "${CFLAGS_[@]}" "${WARN[@]}" -I"$dir" -shared -fPIC -Wl,-soname,libekf_allocator.so.0.1 \
    -o "$dir/libekf_allocator.so" "$3"
  run ln -sf libekf_allocator.so "$dir/libekf_allocator.so.0.1"
  run $CC "${CFLAGS_[@]}" "${WARN[@]}" -I"$dir" -o "$1" "$2" -L"$dir" -lekf_allocator
}
# test-c-native: the C API's driver as C and C++, the README's quickstart, and the program built
# against the older header under valgrind.
cmd_test_c_native() {
  run target/c/native_driver
  run target/c/native_driver_cxx
  run target/c/quickstart
  run "${VALGRIND[@]}" target/c/older_header_driver
}
# The 0.1 program runs with its stand-in library; with the current one the loader refuses it.
cmd_test_first_header() {
  local dir=target/c/first soname
  run env LD_LIBRARY_PATH=$dir $dir/first_header_driver
  readelf -d $dir/first_header_driver | grep -q 'NEEDED.*\[libekf_allocator.so.0.1\]'
  rm -rf $dir/current && mkdir -p $dir/current
  run cp target/release/libekf_allocator.so $dir/current/
  soname=$(readelf -d target/release/libekf_allocator.so | sed -n 's/.*SONAME.*\[\(.*\)\]/\1/p')
  [ -n "$soname" ] || fail "target/release/libekf_allocator.so has no soname"
  ln -s libekf_allocator.so "$dir/current/$soname"
  echo "the current library, installed under its soname $soname"
  if LD_LIBRARY_PATH=$dir/current $dir/first_header_driver 2> $dir/refused.txt; then
    fail "the 0.1 program ran against the 0.2 library"; fi
  grep -q 'libekf_allocator.so.0.1: cannot open shared object file' $dir/refused.txt
  echo "the loader refuses the 0.1 program with the current library: $(cat $dir/refused.txt)"
}

# validate FMU...: fmpy's validate_fmu on each, and the platforms each has.
cmd_validate() {
  "$VENV_PY" - "$@" <<'EOF'
import sys, fmpy, fmpy.validation as v
bad = {f: v.validate_fmu(f) for f in sys.argv[1:]}
for f in bad:
    print(f, "platforms:", ", ".join(fmpy.supported_platforms(f)))
for f, ps in bad.items():
    for p in ps:
        print(f, "problem:", p)
print(len(bad), "FMUs validated,", sum(map(len, bad.values())), "problems")
sys.exit(any(bad.values()))
EOF
}

# robot-fmus URDF TIP TASK NAME FMI OUT: the values exactly as given (make quotes each).
cmd_robot_fmus() {
  [ -n "$1" ] && [ -n "$2" ] && [ -n "$3" ] && [ -n "$4" ] || {
    echo "make robot-fmus: give URDF=<file> TIP=<link> TASK=<planar|position|pose> NAME=<Name>" >&2
    exit 2; }
  target/release/eka-fmu robot --urdf "$1" --tip "$2" --task "$3" --name "$4" --fmi "$5" --out "$6" \
    ${7:+--ts "$7"}
}
# shipped-robot-fmus FMU_DIR FMU3_DIR NAME URDF TIP TASK...: each pair as FMI 2.0 (with its SSP
# system) and FMI 3.0. print-shipped-robots NAME URDF TIP TASK...: one NAME:URDF:TIP:TASK a line.
cmd_shipped_robot_fmus() {
  local fmu=$1 fmu3=$2; shift 2
  while [ $# -gt 0 ]; do
    run target/release/eka-fmu robot --name "$1" --urdf "$2" --tip "$3" --task "$4" --out "$fmu" --ssp
    run target/release/eka-fmu robot --name "$1" --urdf "$2" --tip "$3" --task "$4" --fmi 3 --out "$fmu3"
    shift 4
  done
}
cmd_print_shipped_robots() { while [ $# -gt 0 ]; do echo "$1:$2:$3:$4"; shift 4; done; }

# install, uninstall: the header, the C++ wrapper (docs/robot-api.md), the library under its real
# name, its soname (build.rs sets it) and -l names, ekf_allocator.pc for pkg-config, and the
# CMake package of find_package(ekf_allocator) (target ekf_allocator::ekf_allocator).
install_vars() {
  LIB=target/release/libekf_allocator.so
  VERSION=$(sed -n 's/^version = "\(.*\)"/\1/p' Cargo.toml | head -1)
  REALNAME=libekf_allocator.so.$VERSION
  CMAKE_PKG=$LIBDIR/cmake/ekf_allocator
  SONAME=$(readelf -d $LIB 2>/dev/null | sed -n 's/.*Library soname: \[\(.*\)\].*/\1/p') || SONAME=
}
cmd_install() {
  install_vars
  [ -n "$SONAME" ] || fail "$LIB has no soname (build.rs sets it on Linux)"
  local d=$DESTDIR t=packaging/install f
  run install -d "$d$INCLUDEDIR" "$d$LIBDIR/pkgconfig" "$d$CMAKE_PKG"
  run install -m 644 include/ekf_allocator.h include/ekf_allocator.hpp "$d$INCLUDEDIR/"
  run install -m 755 $LIB "$d$LIBDIR/$REALNAME"
  run ln -sfn "$REALNAME" "$d$LIBDIR/$SONAME"
  run ln -sfn "$SONAME" "$d$LIBDIR/libekf_allocator.so"
  for f in pkgconfig/ekf_allocator.pc cmake/ekf_allocator/ekf_allocatorConfig.cmake \
      cmake/ekf_allocator/ekf_allocatorConfigVersion.cmake; do
    echo "substitute $t/$(basename $f).in > $d$LIBDIR/$f"
    sed -e "s|@PREFIX@|$PREFIX|g" -e "s|@LIBDIR@|$LIBDIR|g" -e "s|@INCLUDEDIR@|$INCLUDEDIR|g" \
      -e "s|@VERSION@|$VERSION|g" -e "s|@REALNAME@|$REALNAME|g" -e "s|@SONAME@|$SONAME|g" \
      "$t/$(basename $f).in" > "$d$LIBDIR/$f"
  done
  # The dynamic loader's cache knows a new library in a system directory only after ldconfig.
  if [ -z "$d" ] && [ "$(id -u)" = 0 ] && command -v ldconfig >/dev/null; then
    case "$LIBDIR" in /usr/lib|/usr/local/lib|/usr/lib64|/usr/local/lib64) run ldconfig ;; esac
  fi
}
# Exactly what install wrote; the soname link is found from the installed file when the build
# tree has gone. The directories other packages share are left.
cmd_uninstall() {
  install_vars
  local d=$DESTDIR
  run rm -f "$d$INCLUDEDIR/ekf_allocator.h" "$d$INCLUDEDIR/ekf_allocator.hpp" \
    "$d$LIBDIR/$REALNAME" "$d$LIBDIR/libekf_allocator.so" ${SONAME:+"$d$LIBDIR/$SONAME"} \
    "$d$LIBDIR/pkgconfig/ekf_allocator.pc" "$d$CMAKE_PKG/ekf_allocatorConfig.cmake" \
    "$d$CMAKE_PKG/ekf_allocatorConfigVersion.cmake" \
    $(find "$d$LIBDIR" -maxdepth 1 -name 'libekf_allocator.so.*' -type l -lname "$REALNAME" 2>/dev/null)
  [ ! -d "$d$CMAKE_PKG" ] || rmdir --ignore-fail-on-non-empty "$d$CMAKE_PKG"
}

# bench OUT PYTHON: the allocators' and the FMU's divan benchmarks, and the plot of the first.
cmd_bench() {
  mkdir -p "$1"
  echo "$CARGO bench --bench allocate | tee $1/bench-allocate.txt"
  $CARGO bench --bench allocate | tee "$1/bench-allocate.txt"
  echo "$CARGO bench --bench fmu | tee $1/bench-fmu.txt"
  $CARGO bench --bench fmu | tee "$1/bench-fmu.txt"
  run "$2" scripts/bench_plot.py "$1/bench-allocate.txt" --out "$1"
}
# bench-step OUT FMU_DIR FMU3_DIR: the divan median of the bare EKF step (ekf2 generic n = 3), the packaged
# EkfAllocator's step through its C ABI (median of BENCH_STEP_RUNS x BENCH_STEP_STEPS steps of
# tests/c/bench_step.c), and their difference, the cost of the FMI frame, in µs; then that step
# (three fmi2SetReal) against eka_allocator_step in alternated batches (tests/c/bench_frame.c),
# the shipped PandaAllocator's against eka_robot_allocator_step (tests/c/bench_frame_robot.c), and
# the FMI 3.0 EkfAllocator's of FMU3_DIR against eka_allocator_step
# (tests/c/bench_frame3.c).
cmd_bench_step() {
  local out=$1 fmu=$2 fmu3=$3 exe=target/c/bench_step steps=$BENCH_STEP_STEPS runs=$BENCH_STEP_RUNS
  local md guid h in0 out0 so bare f
  mkdir -p "$out"
  echo "$CARGO bench --bench allocate -- 'ekf2::generic::3\$' | tee $out/bench-step-ekf.txt"
  $CARGO bench --bench allocate -- 'ekf2::generic::3$' | tee "$out/bench-step-ekf.txt"
  # The model description, library, GUID (FMI 3.0: instantiationToken) and step size of the FMU
  # $fmu/$1, or with $2 and $3 of the FMU $2/$1 and its library for the platform $3.
  of() {
    md=${2:-$fmu}/$1/modelDescription.xml so=${2:-$fmu}/$1/binaries/${3:-linux64}/$1.so
    guid=$(sed -n 's/.* \(guid\|instantiationToken\)="\([^"]*\)".*/\2/p' "$md" | head -1)
    h=$(sed -n 's/.*<DefaultExperiment.* stepSize="\([^"]*\)".*/\1/p' "$md" | head -1)
  }
  # The value reference of the variable $1 (an FMI 2.0 ScalarVariable, an FMI 3.0 Float64...).
  vr() { sed -n "s/.*<[A-Za-z0-9]* name=\"$1\" valueReference=\"\([0-9]*\)\".*/\1/p" "$md"; }
  of EkfAllocator
  in0=$(vr 'y_ref\[1\]') out0=$(vr 'tau\[1\]')
  echo "$exe $so $guid $in0 $out0 $h $steps $runs"
  "$exe" "$so" "$guid" "$in0" "$out0" "$h" "$steps" "$runs" > "$out/bench-step-fmu.txt" \
    || { cat "$out/bench-step-fmu.txt"; exit 1; }
  cat "$out/bench-step-fmu.txt"
  awk -F'│' '/─ 3 /{ split($3, m, " "); bare = m[1] / (m[2] == "ns" ? 1000 : 1) }
    END { printf "%.3f\n", bare }' "$out/bench-step-ekf.txt" > "$out/bench-step-bare.txt"
  bare=$(cat "$out/bench-step-bare.txt") f=$(sed -n 's/^fmu_step_us //p' "$out/bench-step-fmu.txt")
  awk -v b="$bare" -v f="$f" 'BEGIN {
    printf "bare EKF step (allocate ekf2 n=3, median): %.3f us\n", b
    printf "EkfAllocator step via the C ABI (median):  %.3f us\n", f
    printf "the FMI frame (difference):                %.3f us\n", f - b }' | tee "$out/bench-step.txt"
  echo "target/c/bench_frame $so $guid $in0 $out0 $h"
  target/c/bench_frame "$so" "$guid" "$in0" "$out0" "$h" | tee "$out/bench-frame.txt"
  of PandaAllocator
  local robot=("$fmu/PandaAllocator" "$(vr 'q\[1\]')" "$(vr 'qd\[1\]')" "$(vr 'dq\[1\]')"
    "$so" "$guid" "$(vr 'y_ref\[1\]')" "$(vr 'tau\[1\]')" "$h")
  echo "target/c/bench_frame_robot ${robot[*]}"
  target/c/bench_frame_robot "${robot[@]}" | tee "$out/bench-frame-robot.txt"
  of EkfAllocator "$fmu3" x86_64-linux
  local planar3=("$(vr q)" "$(vr qd)" "$(vr dq)" "$so" "$guid" "$(vr y_ref)" "$(vr tau)" "$h")
  echo "target/c/bench_frame3 ${planar3[*]}"
  target/c/bench_frame3 "${planar3[@]}" | tee "$out/bench-frame3.txt"
}

# test-aarch64 FMU3_DIR MODEL...: every FMI 3.0 FMU's aarch64-linux library run by the C driver
# under qemu-user against its x86-64 run; two closed loops of pairs (tests/c/fmi3_loop.c), the
# paper's scenario and the Panda to a pose, likewise (AARCH64_TOL, AARCH64_LOOP_TOL above).
cmd_test_aarch64() {
  local fmu3=$1 tol=$AARCH64_TOL loop_tol=$AARCH64_LOOP_TOL out=target/c/aarch64/runs m; shift
  local qemu=(qemu-aarch64 -L /usr/aarch64-linux-gnu)
  mkdir -p $out
  for m in "$@"; do
    run target/c/fmi3_driver "$fmu3/$m" "$m" "$out/$m.x86_64" > /dev/null
    run "${qemu[@]}" target/c/aarch64/fmi3_driver "$fmu3/$m" "$m" "$out/$m.aarch64"
  done
  local x86=target/c/fmi3_loop arm=("${qemu[@]}" target/c/aarch64/fmi3_loop)
  local paper=("$fmu3/EkfAllocator" EkfAllocator "$fmu3/PlanarArm" PlanarArm 62)
  local paper_at=(0,3.141592653589793,3.141592653589793 0:-1.2,0 31:0,0)
  local panda=("$fmu3/PandaAllocator" PandaAllocator "$fmu3/PandaArm" PandaArm 2)
  run $x86 "${paper[@]}" $out/paper.x86_64 "${paper_at[@]}"
  run "${arm[@]}" "${paper[@]}" $out/paper.aarch64 "${paper_at[@]}"
  run $x86 "${panda[@]}" $out/panda.x86_64 - 0:0.4,0.1,0.5,0,1,0,0
  run "${arm[@]}" "${panda[@]}" $out/panda.aarch64 - 0:0.4,0.1,0.5,0,1,0,0
  run "$VENV_PY" scripts/compare_runs.py --tol "$tol" \
    $(for m in "$@"; do echo "$out/$m.x86_64 $out/$m.aarch64"; done) \
    $out/paper.x86_64.y $out/paper.aarch64.y $out/panda.x86_64.y $out/panda.aarch64.y
  run "$VENV_PY" scripts/compare_runs.py --tol "$loop_tol" \
    $out/paper.x86_64 $out/paper.aarch64 $out/panda.x86_64 $out/panda.aarch64
}

# test-robust: tests/fmu_abi.rs on the packaged FMUs (FMU_DIR, ABI_LOGGER, FUZZ_SEQUENCES and
# FUZZ_SEED from make), with the venv's FMI headers.
cmd_test_robust() {
  run env CC="$CC" $CARGO test --release --test fmu_abi -- --ignored --test-threads=2
}
# robustness-totals MAKE...: test-robust and memcheck-robust, their totals into one file.
cmd_robustness_totals() {
  local totals=$PWD/target/robustness-totals.txt
  rm -f "$totals"
  run env ROBUSTNESS_TOTALS="$totals" "$@" --no-print-directory test-robust memcheck-robust
  cat "$totals"
}
# memcheck-robust: tests/fmu_abi.rs's binary under valgrind, LEAK_CYCLES leak cycles, then a
# shorter fuzz run (MEMCHECK_FUZZ sequences: every path of the fuzzer, at valgrind's speed).
cmd_memcheck_robust() {
  local bin t
  run $CARGO test --release --test fmu_abi --no-run
  bin=$($CARGO test --release --test fmu_abi --no-run --message-format=json 2>/dev/null \
    | sed -n 's/.*"executable":"\([^"]*fmu_abi[^"]*\)".*/\1/p' | tail -1)
  for t in leak_cycles fuzz_call_sequences; do
    run env LEAK_CYCLES="$LEAK_CYCLES" FUZZ_SEQUENCES="$MEMCHECK_FUZZ" valgrind -q --leak-check=full \
      --show-possibly-lost=no --errors-for-leak-kinds=definite,indirect --error-exitcode=9 \
      --suppressions=tests/valgrind/glibc-dlopen.supp "$bin" --ignored --exact $t --test-threads=1
  done
}

# test-robot-examples: examples/robot and the C++ driver against `make install` into a private
# prefix (help.txt and docs/robot-api.md say what is checked); a step's output goes to a log there, shown
# only when the step fails.
quiet() {
  local log=$EX/$1.log; shift
  "$@" > "$log" 2>&1 || { cat "$log"; fail "$(basename "$log" .log) failed (log: $log)"; }
}
cmd_test_robot_examples() {
  EX=target/robot-examples
  local prefix=$PWD/$EX/prefix build=$EX/build pkg=$EX/pkgconfig exe
  local args=(packaging/robots/panda.urdf panda_hand_tcp 2) san=(-fsanitize=address,undefined
    -fno-sanitize-recover=all -fno-omit-frame-pointer)
  rm -rf $EX && mkdir -p $pkg
  quiet install make --no-print-directory install PREFIX="$prefix"
  echo "installed into $prefix"
  local flags; read -ra flags <<< "$(PKG_CONFIG_PATH=$prefix/lib/pkgconfig pkg-config --cflags \
    --libs ekf_allocator) -Wl,-rpath,$prefix/lib"
  cmake_build() { cmake -S examples/robot -B $build -DCMAKE_BUILD_TYPE=Release \
    -DCMAKE_PREFIX_PATH="$prefix" && cmake --build $build --parallel 2; }
  pkg_build() { $CC -std=c99 -O2 "${WARN[@]}" examples/robot/panda_loop.c "${flags[@]}" -lm \
    -o $pkg/panda_loop && $CXX -std=c++17 -O2 "${WARN[@]}" examples/robot/panda_loop.cpp \
    "${flags[@]}" -o $pkg/panda_loop_cpp; }
  quiet cmake cmake_build
  quiet pkg-config pkg_build
  echo "built examples/robot with find_package (CMake) and with pkg-config"
  for exe in $build/panda_loop $build/panda_loop_cpp $pkg/panda_loop $pkg/panda_loop_cpp; do
    $exe "${args[@]}" > $exe.out 2> $exe.err || { cat $exe.err; fail "$exe failed"; }
    cmp $build/panda_loop.out $exe.out || fail "$exe.out differs"
    cmp $build/panda_loop.err $exe.err || fail "$exe.err differs"
  done
  echo "panda_loop ${args[*]}: C and C++, CMake and pkg-config: stdout byte-identical" \
    "($(wc -l < $build/panda_loop.out) samples), $(cat $build/panda_loop.err)"
  awk '/^```cpp$/ { f = 1; next } /^```$/ { if (f) exit } f' docs/robot-api.md > $EX/doc_example.cpp
  quiet doc-example $CXX -std=c++17 -O2 "${WARN[@]}" $EX/doc_example.cpp "${flags[@]}" -o $EX/doc_example
  printf 'docs/robot-api.md example: '; $EX/doc_example
  driver_build() { $CXX -std=c++17 -O1 -g "${WARN[@]}" -pthread tests/c/robot_driver.cpp \
    "${flags[@]}" -o $EX/robot_driver && $CXX -std=c++17 -O1 -g "${WARN[@]}" "${san[@]}" -pthread \
    tests/c/robot_driver.cpp "${flags[@]}" -o $EX/robot_driver_asan; }
  quiet driver driver_build
  printf 'robot_driver:           '; $EX/robot_driver packaging/robots/panda.urdf
  printf 'robot_driver, valgrind: '; "${VALGRIND[@]}" $EX/robot_driver packaging/robots/panda.urdf
  printf 'robot_driver, ASan:     '
  ASAN_OPTIONS=detect_leaks=1 UBSAN_OPTIONS=print_stacktrace=1 $EX/robot_driver_asan packaging/robots/panda.urdf
}

# test-robot-c: tests/c/robot_c_driver.c on the shipped Panda, against the library that
# robot-c-installed put in target/robot-capi/prefix (through pkg-config, as its users build): as
# C99 and C++17, with ASan and UBSan. memcheck-robot-c: the C99 driver under valgrind (test-deep).
cmd_memcheck_robot_c() { cmd_test_robot_c memcheck; }
cmd_test_robot_c() {
  local dir=target/robot-capi prefix=$PWD/target/robot-capi/prefix pkg warn=("${WARN[@]}" -Itests/c)
  local args=(packaging/robots/panda.urdf panda_hand_tcp)
  read -ra pkg <<< "$(PKG_CONFIG_PATH=$prefix/lib/pkgconfig pkg-config --cflags --libs ekf_allocator)"
  pkg+=("-Wl,-rpath,$prefix/lib" -lpthread -lm)
  mkdir -p $dir
  run $CC -std=c99 "${warn[@]}" -o $dir/driver tests/c/robot_c_driver.c "${pkg[@]}"
  if [ "${1:-}" = memcheck ]; then
    run "${VALGRIND[@]}" $dir/driver "${args[@]}" 0.5
    return
  fi
  run $CXX -x c++ -std=c++17 "${warn[@]}" -o $dir/driver_cxx tests/c/robot_c_driver.c -x none "${pkg[@]}"
  run $CC -std=c99 -g -fsanitize=address,undefined -fno-omit-frame-pointer -fno-sanitize-recover=all \
    "${warn[@]}" -o $dir/driver_asan tests/c/robot_c_driver.c "${pkg[@]}"
  run $dir/driver "${args[@]}"
  run $dir/driver_cxx "${args[@]}"
  run env ASAN_OPTIONS=detect_leaks=1 $dir/driver_asan "${args[@]}"
}
# test-win64 FMU_DIR: tests/platforms/scenario.c, the paper's 62 s scenario (as the Rust has it:
# fmu-package --scenario) through the fmi2* exports, natively over the linux64 libraries and built
# by mingw under wine over the win64 DLLs; the two end effectors within SCENARIO_TOL.
cmd_test_win64() {
  local wine=/usr/lib/wine/wine64 s=target/c/paper-scenario.txt
  cmd_need $wine wine64 'leave Windows out with PLATFORMS=linux64'
  echo "target/release/fmu-package --scenario > $s"; target/release/fmu-package --scenario > $s
  run target/c/scenario run "$1" linux64 target/c/scenario-linux64.bin $s
  # wineserver keeps its socket in a wine-XXXXXX folder of TMPDIR that outlives it: it gets a
  # folder of its own, removed once the server has exited.
  local w=(env WINEPREFIX="$PWD/target/wine" TMPDIR="$PWD/target/wine-tmp" WINEDEBUG=-all
    WINEDLLOVERRIDES='mscoree,mshtml=')
  mkdir -p target/wine-tmp
  if [ ! -f target/wine/system.reg ]; then
    # Making the prefix, wine says so in two lines, and that wineboot could not start the 32-bit
    # rundll32 (c0000135: Debian's wine64 has no 32-bit half, which a 64-bit program never
    # needs). Those three lines are dropped; anything else it prints is shown.
    echo "wineboot --init: the wine prefix target/wine"
    { "${w[@]}" $wine wineboot --init && "${w[@]}" /usr/lib/wine/wineserver -w; } 2>&1 |
      { grep -v -F -e "created the configuration directory" -e 'syswow64\\rundll32.exe": c0000135' \
          -e "has been updated" >&2 || true; }
  fi
  run "${w[@]}" $wine target/win64/scenario.exe run "$1" win64 target/c/scenario-win64.bin $s
  "${w[@]}" /usr/lib/wine/wineserver -w
  rm -rf target/wine-tmp
  run target/c/scenario compare target/c/scenario-linux64.bin target/c/scenario-win64.bin "$SCENARIO_TOL"
}

# wheel PLATFORMS: the Python package of src/generator (eka-fmu and the libraries it carries).
# maturin links with a zig of its own: its own target directory too (target/zig's would rebuild).
cmd_wheel() {
  local bin; bin=$PWD/$(dirname "$VENV_PY")
  PATH="$bin:$PATH" run env EKA_FMU_PLATFORMS="$1" "$bin/maturin" build --quiet --release --zig \
    --compatibility manylinux2014 -m src/generator/Cargo.toml --target-dir target/wheel --out target/wheels
}
# robots-list: every URDF of example-robot-data (the venv's wheel: `import example_robot_data`
# fails there, its files are under cmeel.prefix) and the tips eka-fmu would make a pair of.
cmd_robots_list() {
  local dir; dir=$(cmd_cmeel)/cmeel.prefix/share/example-robot-data/robots
  [ -d "$dir" ] || fail "$dir: no example-robot-data in $VENV_PY's environment (requirements.txt)"
  target/release/eka-fmu tips "$dir"
}

# pin-peer OUT SRC: the Pinocchio peer, compiled with the wheel's own headers and libraries
# (cmeel.prefix in the venv) and the definitions that its pinocchioTargets.cmake exports for
# pinocchio_headers, pinocchio_default and pinocchio_parsers (generator expressions dropped);
# ROBOT_CXXFLAGS and NATIVE_LDFLAGS in the environment. About 3 minutes.
cmd_cmeel() { "$VENV_PY" -c 'import sysconfig; print(sysconfig.get_paths()["purelib"])'; }
cmd_pin_peer() {
  local prefix cfg defs; prefix=$(cmd_cmeel)/cmeel.prefix
  cfg=$prefix/lib/cmake/pinocchio/pinocchioTargets.cmake
  [ -f "$cfg" ] || fail "$cfg: no Pinocchio CMake config (the pin wheel of requirements.txt)"
  local targets='/^add_library(pinocchio::pinocchio_\(headers\|default\|parsers\) /,/^)/'
  read -ra defs <<< "$(sed -n "${targets}s/.*INTERFACE_COMPILE_DEFINITIONS \"\(.*\)\"/\1/p" "$cfg" \
    | tr ';' '\n' | grep -v '^\\\?\$<' | grep . | sort -u | sed 's/^/-D/' | tr '\n' ' ')"
  echo "$CXX $ROBOT_CXXFLAGS ${defs[*]} -I$prefix/include ... -o $1"
  # shellcheck disable=SC2086 # the flags are words
  $CXX $ROBOT_CXXFLAGS "${defs[@]}" -Iinclude -isystem "$prefix/include" -I/usr/include/eigen3 \
    -o "$1" "$2" -L"$prefix/lib" -Wl,-rpath,"$(realpath "$prefix/lib")" -lpinocchio_parsers \
    -lpinocchio_default -lboost_filesystem -lboost_serialization $NATIVE_LDFLAGS
}

# test-importers FMU_DIR IMPORTERS FMUSIM SSP: the paper's scenario through fmusim and OMSimulator.
cmd_test_importers() {
  run "$VENV_PY" tests/importers/check_importers.py --fmu-dir "$1" --work "$2/run" \
    --fmusim-loop "$2/fmusim_loop" --fmusim "$3" --oms-loop "$2/oms_loop" --ssp "$4"
}
# importers-src: FMUSIM_SRC and OMSIMULATOR_SRC given, at the versions that
# tests/importers/pins.sha256 fingerprints (the folders are only read).
cmd_importers_src() {
  local v
  for v in FMUSIM_SRC OMSIMULATOR_SRC; do
    [ -n "${!v}" ] && [ -d "${!v}" ] ||
      { echo "$v must name a source folder (see docs/fmus.md, make test-importers)"; exit 2; }
  done
  grep -v '^#' tests/importers/pins.sha256 | while read -r hash var path; do
    case $var in FMUSIM_SRC) echo "$hash  $FMUSIM_SRC/$path" ;; *) echo "$hash  $OMSIMULATOR_SRC/$path" ;; esac
  done | sha256sum --quiet -c - \
    || { echo "a source folder is not at the version pinned in tests/importers/pins.sha256"; exit 2; }
}
# importer FILE: one of the importers' files under target/importers, built out of tree (niced,
# IMPORTERS_JOBS jobs). fmusim 0.0.39 links Debian's CVODE, libxml2, zlib and minizip
# (tests/importers/fmusim-debian.cmake) instead of the copies its scripts download, its
# FMUSIM_VERSION a C string literal (build/build.py); the closed loop over its FMI 2.0 layer is our
# file under -Werror and theirs as they are. OMSimulator: its library only (no executable, GUI or
# test suite) from its own 3rdParty folder; it validates an SSD against the SSP schema it finds
# beside its library (as in its pip package), hence the link to the source folder's schema/.
cmd_importer() {
  local dir=target/importers nice; read -ra nice <<< "$IMPORTERS_NICE"
  case $1 in
    */fmusim)
      mkdir -p $dir/fmusim-build
      run "${nice[@]}" cmake -S "$FMUSIM_SRC/fmusim" -B $dir/fmusim-build -DCMAKE_BUILD_TYPE=Release \
        '-DFMUSIM_VERSION="0.0.39"' -DCMAKE_PROJECT_FMUSim_INCLUDE="$PWD/tests/importers/fmusim-debian.cmake" \
        -DEKA_DEPS_DIR="$PWD/$dir/fmusim-build/deps" -DCMAKE_C_FLAGS=-DSUN_COMM_NULL=NULL \
        "-DCMAKE_C_STANDARD_LIBRARIES=-lminizip $(pkg-config --static --libs libxml-2.0)"
      run "${nice[@]}" make -C $dir/fmusim-build -j"$IMPORTERS_JOBS" fmusim
      run "$1" --version ;;
    */fmusim_loop)
      local o=$dir/fmusim-loop-obj; mkdir -p $o
      run $CC "${CFLAGS_[@]}" "${WARN[@]}" -I"$FMUSIM_SRC/include" -c -o $o/loop.o tests/importers/fmusim_loop.c
      run $CC -std=gnu11 -O1 -g -I"$FMUSIM_SRC/include" -c -o $o/FMI.o "$FMUSIM_SRC/src/FMI.c"
      run $CC -std=gnu11 -O1 -g -I"$FMUSIM_SRC/include" -c -o $o/FMI2.o "$FMUSIM_SRC/src/FMI2.c"
      run $CC -o "$1" $o/loop.o $o/FMI.o $o/FMI2.o -ldl ;;
    */libOMSimulator.so)
      mkdir -p $dir/omsimulator-build
      run "${nice[@]}" cmake -S "$OMSIMULATOR_SRC" -B $dir/omsimulator-build -DCMAKE_BUILD_TYPE=Release \
        -DOMS_ENABLE_OMSimulator=OFF
      run "${nice[@]}" make -C $dir/omsimulator-build -j"$IMPORTERS_JOBS" OMSimulatorLib ;;
    */oms_loop)
      local lib=$dir/omsimulator-build/src/OMSimulatorLib
      run ln -sfn "$(realpath -s "$OMSIMULATOR_SRC")/schema" $lib/schema
      run $CC "${CFLAGS_[@]}" "${WARN[@]}" -I"$OMSIMULATOR_SRC/include" -o "$1" tests/importers/oms_loop.c \
        -L$lib -Wl,-rpath,"$PWD/$lib" -lOMSimulator -lm ;;
    *) fail "importer: no recipe for $1" ;;
  esac
}

# bench-quality [SCHEDULER]: the quality harness's QUALITY_CASES random cases per method on both
# cores, or with a Dask scheduler on that cluster in chunks of cases (the workers need this
# repository, built, at the same path); the tables into docs/benchmarks.md.
cmd_bench_quality() {
  local md=(--markdown docs/benchmarks.md) args; read -ra args <<< "$QUALITY_ARGS"
  if [ -z "$1" ]; then
    run $CARGO run --release -p eka-tools --bin bench-quality -- --cases "$QUALITY_CASES" "${md[@]}" "${args[@]}"
  else
    run $CARGO build --release -p eka-tools --bin bench-quality
    run "$VENV_PY" scripts/bench_quality_dask.py --scheduler "$1" --cases "$QUALITY_CASES" "${md[@]}" "${args[@]}"
  fi
}
# bench-robots (speed), bench-robot-quality, bench-ik: src/tools' bench-robots against the C++
# peers of target/robot-bench (docs/benchmarks.md says what each measures). TRAC-IK's UR5 test is
# a pose task, so bench-ik takes the pose on both robots (the shipped UR5 FMU: position).
BENCH_ROBOTS=("$CARGO" run --quiet --release -p eka-tools --bin bench-robots --)
PANDA="Panda=$PANDA_URDF:$PANDA_TIP:pose" UR5="UR5=$UR5_URDF:$UR5_TIP" KDL=target/robot-bench/kdl_peer
read -ra ROBOT_BENCH_ARGS_ <<< "$ROBOT_BENCH_ARGS"
cmd_bench_robots() {
  run "${BENCH_ROBOTS[@]}" --speed --robot "$PANDA" --robot "$UR5:position" --kdl-peer $KDL \
    --pin-peer target/robot-bench/pin_peer --peer-cxxflags "$ROBOT_CXXFLAGS" --calls "$ROBOT_CALLS" \
    --batches "$ROBOT_BATCHES" --markdown docs/benchmarks.md "${ROBOT_BENCH_ARGS_[@]}"
}
cmd_bench_robot_quality() {
  run "${BENCH_ROBOTS[@]}" --quality --robot "$PANDA" --robot "$UR5:position" --kdl-peer $KDL \
    --targets "$ROBOT_TARGETS" --markdown docs/benchmarks.md "${ROBOT_BENCH_ARGS_[@]}"
}
cmd_bench_ik() {
  run "${BENCH_ROBOTS[@]}" --ik --robot "$PANDA" --robot "$UR5:pose" --kdl-peer $KDL \
    --poses "$IK_POSES" --markdown docs/benchmarks.md "${ROBOT_BENCH_ARGS_[@]}"
}

# leftovers: the end of `make test` and `make test-deep`. Every recipe runs with TMPDIR set to
# target/tmpdir (the Makefile), so what a run made there and did not remove is a leak of that
# run: name it and fail.
cmd_leftovers() {
  local left; left=$(find "${TMPDIR:?}" -mindepth 1 -maxdepth 2 | sort | head -20)
  [ -z "$left" ] || fail "runs left these in $TMPDIR (every recipe's TMPDIR):
$left"
  echo "no run left anything in $TMPDIR"
}

# stamp: each line of stdin with the seconds since its start in front, and a last line at its end.
stamp() {
  local t0=$SECONDS line
  while IFS= read -r line; do printf '%5d %s\n' $((SECONDS - t0)) "$line"; done
  printf '%5d (end)\n' $((SECONDS - t0))
}
# target-times LOG: the wall seconds of each target's own recipe in a stamped `make --trace` log
# (make runs them one at a time: a target's time runs from its trace line to the next one), most first.
cmd_target_times() {
  awk 'match($0, /target \047[^\047]+\047/) { if (name != "") t[name] += $1 - s
         name = substr($0, RSTART + 8, RLENGTH - 9); s = $1 } { last = $1 }
       END { if (name != "") t[name] += last - s; for (n in t) if (t[n] > 0) printf "%6d s  %s\n", t[n], n }' \
    "${1:?target-times LOG}" | sort -rn
}

# test-fresh-clone DIR: a new user's first run, in CI's form. HEAD cloned into DIR; there `make
# demo`, `make test` (FRESH_GOALS: those two by default) and `make clean`, each timed with the
# load average at its start and end, its log stamped with the seconds since the goal's start and
# the time of each target's recipe (target-times) printed after it; then nothing may be left:
# `git status --ignored` empty in the clone, and the system's temporary folder (/tmp) holding what
# it held before (a shared machine's other work shows there too).
cmd_test_fresh_clone() {
  local dir=${1:?test-fresh-clone DIR} goal t0 l0 before after new left
  rm -rf "$dir" "$dir-logs"; mkdir -p "$dir-logs"
  run git clone --quiet . "$dir"
  before=$(ls -A /tmp | sort)
  for goal in ${FRESH_GOALS:-demo test} clean; do
    t0=$(date +%s) l0=$(cut -d' ' -f1 /proc/loadavg)
    echo "make $goal in $dir (log: $dir-logs/$goal.log)"
    (cd "$dir" && env -u TMPDIR -u MAKEFLAGS -u MAKELEVEL -u PLATFORMS -u AARCH64 -u FRESH_GOALS make --trace $goal 2>&1) |
      stamp > "$dir-logs/$goal.log" ||
      fail "make $goal failed in $dir: the end of $dir-logs/$goal.log:
$(tail -20 "$dir-logs/$goal.log")"
    echo "make $goal: $(( $(date +%s) - t0 )) s, load average $l0 at the start, $(cut -d' ' -f1 /proc/loadavg) at the end; the longest recipes:"
    cmd_target_times "$dir-logs/$goal.log" | head -12
  done
  left=$(git -C "$dir" status --ignored --porcelain)
  [ -z "$left" ] || fail "make clean left in $dir: $left"
  after=$(ls -A /tmp | sort)
  new=$(comm -13 <(echo "$before") <(echo "$after"))
  [ -z "$new" ] || fail "new in /tmp since the clone: $new"
  echo "the clone is as cloned after make clean, and /tmp holds what it held before"
}

c=${1:?usage: scripts/build.sh <command> [args] (the commands are the cmd_ functions)}; shift
"cmd_${c//-/_}" "$@"
