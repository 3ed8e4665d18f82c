#!/usr/bin/env bash
# Mutation check across the layers (make mutation-check, part of make test).
#
# tests/mutants.tsv lists the mutants: a file, an exact text in it, what it becomes, and the one
# test that must fail on it. In one copy of the tree, each mutant in turn is applied, that test
# alone is run (`cargo test -p <package> --lib|--test <target> -- --exact <test>`, so that a
# failure, even an abort of the test binary, is that test's), and the file is put back. A mutant
# is caught only if the named test failed, or the binary died of a signal inside it, the one test
# running; a mutant that passes, fails elsewhere, does not compile, or whose text is not in its
# file exactly once is reported with its list line, and the check fails once all have run. Before
# the first mutant of each package's target, its named tests must pass unmutated (a test that
# always fails would catch everything).
#
# The copy builds in the shared target/: the dependencies are reused, and the copy's crates are
# other package paths, so their artifacts do not replace the real tree's (the copy's root library
# is built as an rlib only, so no cdylib of it lands in target/debug). Its workspace crates build
# at opt-level 0 without debuginfo (the dependencies keep the test profile's opt-level 3): each
# mutant recompiles its crate (incrementally), which dominates the cost, and the named tests are
# small enough to run unoptimised (at opt-level 1 the whole check took twice as long). The list
# keeps each layer's lines together, so that a crate below is rebuilt once, after its last mutant.
set -euo pipefail
cd "$(dirname "$0")/.."
CARGO=${CARGO:-cargo}
list=tests/mutants.tsv
work=target/mutation/crate
logs=target/mutation
start=$SECONDS

rm -rf "$work"
mkdir -p "$work"
# Not cp -p: the copy's files must be newer than the artifacts of the last run, whose final
# build of each crate may be a mutant's.
cp -r Cargo.toml Cargo.lock build.rs cbindgen.toml src include benches examples tests packaging "$work"/
python3 - "$work/Cargo.toml" <<'PY'
import sys
path = sys.argv[1]
s = open(path).read()
lib = 'crate-type = ["cdylib", "rlib"]'
if s.count(lib) != 1:
    sys.exit(f"mutation-check: {lib!r} is not in Cargo.toml exactly once; update this script")
s = s.replace(lib, 'crate-type = ["rlib"]')
for p in ["ekf_allocator", "eka-core", "eka-chain", "eka-engine", "eka-fmi2", "eka-fmi3", "eka-models"]:
    s += f'\n[profile.test.package."{p}"]\nopt-level = 0\ndebug = false\n'
open(path, "w").write(s)
PY

# Replaces the text of one list line in the copy: exactly once, or an error naming the line.
mutate() {
  python3 - "$@" <<'PY'
import sys
path, old, new, where, name = sys.argv[1:]
s = open(path).read()
n = s.count(old)
if n != 1:
    sys.exit(f"{where}: the text is in {name} {n} times, not once; update the list: {old!r}")
open(path, "w").write(s.replace(old, new))
PY
}

# CARGO test in the copy: test_in <log> <package> <target> <test>...; each test run alone, by its
# exact name, one thread (libtest prints a test's name before running it).
test_in() {
  local log=$1 pkg=$2 target=$3 sel
  shift 3
  if [ "$target" = lib ]; then sel=(--lib); else sel=(--test "$target"); fi
  CARGO_TARGET_DIR=$PWD/target timeout 600 "$CARGO" test --manifest-path "$work/Cargo.toml" \
    -p "$pkg" "${sel[@]}" -- --exact "$@" --test-threads=1 >"$log" 2>&1
}

total=0
caught=0
bad=()
lineno=0
group=
while IFS= read -r line || [ -n "$line" ]; do
  lineno=$((lineno + 1))
  case "$line" in '' | '#'*) continue ;; esac
  where="$list:$lineno"
  total=$((total + 1))
  IFS=$'\t' read -r -a f <<<"$line"
  if [ "${#f[@]}" -ne 7 ]; then
    echo "mutation-check: $where has ${#f[@]} tab-separated fields, not 7"
    bad+=("$where")
    continue
  fi
  file=${f[0]} from=${f[1]} to=${f[2]} pkg=${f[3]} target=${f[4]} test=${f[5]} what=${f[6]}
  if [ ! -f "$work/$file" ]; then
    echo "mutation-check: $where: no file $file"
    bad+=("$where")
    continue
  fi
  # Before the first mutant of a package's target, its named tests must pass unmutated: a test
  # that fails anyway would "catch" every mutant.
  if [ "$group" != "$pkg $target" ]; then
    group="$pkg $target"
    mapfile -t named < <(awk -F '\t' -v p="$pkg" -v t="$target" \
      '!/^#/ && NF == 7 && $4 == p && $5 == t { print $6 }' "$work/$list" | sort -u)
    log=$logs/log-$lineno-unmutated.txt
    if test_in "$log" "$pkg" "$target" "${named[@]}" &&
      grep -q "^test result: ok. ${#named[@]} passed" "$log"; then
      echo "mutation-check: $pkg $target: the ${#named[@]} named tests pass unmutated"
    else
      echo "mutation-check: $where: the named tests of $pkg $target do not all pass unmutated; see $log"
      bad+=("$where")
    fi
  fi
  cp "$work/$file" "$logs/original"
  if ! msg=$(mutate "$work/$file" "$from" "$to" "$where" "$file" 2>&1); then
    echo "mutation-check: $msg"
    bad+=("$where")
    continue
  fi
  log=$logs/log-$lineno.txt
  t0=$SECONDS
  rc=0
  test_in "$log" "$pkg" "$target" "$test" || rc=$?
  # Put the file back with a new mtime (cat, not cp -p): cargo must see it newer than the
  # mutant's build, or it would keep the mutant's artifacts.
  cat "$logs/original" >"$work/$file"
  dt=$((SECONDS - t0))
  verdict=
  if grep -q 'error\[E[0-9]*\]\|^error: could not compile' "$log"; then
    verdict="does not compile (a mutant must); see $log"
  elif [ "$rc" -eq 0 ]; then
    verdict="SURVIVED: $test passed"
  elif [ "$rc" -eq 124 ]; then
    verdict="timed out after 600 s; see $log"
  elif ! grep -qx 'running 1 test' "$log"; then
    verdict="$test is not one test of $pkg $target (or the build failed); see $log"
  elif grep -qxF "test $test ... FAILED" "$log"; then
    caught=$((caught + 1))
    echo "mutation-check: caught by $test (${dt} s): $what"
    continue
  elif last=$(grep '^test ' "$log" | tail -n 1) && [[ "$last" == "test $test ... "* ]] &&
    ! grep -q '^test result:' "$log" && grep -q "process didn't exit successfully.*signal" "$log"; then
    # The binary died of a signal inside the one test it ran, before it could report a result.
    caught=$((caught + 1))
    echo "mutation-check: caught by $test, which aborted the test binary (${dt} s): $what"
    continue
  else
    verdict="failed, but not in $test; see $log"
  fi
  echo "mutation-check: $where ($what): $verdict"
  bad+=("$where")
# The copy's list: editing tests/mutants.tsv during a run does not move the lines read.
done <"$work/$list"

echo "mutation-check: ${caught} of ${total} mutants caught ($((SECONDS - start)) s)"
if [ "${#bad[@]}" -ne 0 ]; then
  echo "mutation-check: not caught for the right reason: ${bad[*]}"
  exit 1
fi
rm -rf "$work" "$logs"/log-*.txt "$logs/original"
