# Robot FMU pairs (issues 10 and 19; docs/robots.md). The two generic robot libraries
# (src/robots/allocator and arm) are built once per platform with the other FMUs' libraries
# (FMU_CRATES, mk/platforms.mk) and serve any robot: each FMU carries its robot in resources/.
# eka-fmu (src/generator) carries those libraries of every platform of PLATFORMS and writes a
# robot's pair from its URDF with no compiler. Included by the top-level Makefile (CARGO and
# FMU_DIR are named there).
#
#   make robot-fmus URDF=<file> TIP=<link> TASK=<planar|position|pose> NAME=<Name> [FMI=3]
#
# a thin call of `eka-fmu robot`: it checks the URDF, TIP, TASK and NAME (one error line, nothing
# written) before it writes `<NAME>Allocator.fmu` and `<NAME>Arm.fmu` into FMU_DIR (FMI 2.0), or
# with FMI=3 into FMU3_DIR unless FMU_DIR is given. Each value
# reaches eka-fmu as one argument, taken unexpanded ($(value)) and single-quoted for the shell: a
# quote, a space, a `$(shell ...)` or a `$(...)` in it is a character of the value, not make or
# shell syntax, and eka-fmu refuses what is not a valid value.

EKA_FMU := target/release/eka-fmu
# $(call arg,VAR): the value of make variable VAR as written, unexpanded, as one shell word.
arg = '$(subst ','\'',$(value $(1)))'

.PHONY: eka-fmu robot-fmus shipped-robot-fmus print-shipped-robots wheel

# make exports command-line variables to every recipe's environment, expanding them to do so:
# a `$(shell ...)` in one would run then, in any recipe. These four are read only through `arg`.
unexport URDF TIP TASK NAME FMI

# After the platforms' libraries of both standards (cargo rebuilds eka-fmu when one of them
# changed).
eka-fmu: $(addprefix lib-,$(PLATFORMS)) $(addprefix lib3-,$(PLATFORMS3))
	$(CARGO) build --quiet --release -p eka-fmu

# The Python wheel (src/generator/pyproject.toml): eka-fmu, linked by zig for glibc 2.17 as the
# libraries it carries, and the package ekf_allocator (robot_fmus, simulate_pair), into
# target/wheels. maturin is a build tool of requirements-build.txt.
wheel: $(addprefix lib-,$(PLATFORMS)) $(addprefix lib3-,$(PLATFORMS3))
	PATH="$(CURDIR)/$(VENV)/bin:$$PATH" $(VENV)/bin/maturin build --quiet --release \
	  --zig --compatibility manylinux2014 -m src/generator/Cargo.toml --out target/wheels

robot-fmus: eka-fmu
	@if [ -z $(call arg,URDF) ] || [ -z $(call arg,TIP) ] || [ -z $(call arg,TASK) ] || \
	  [ -z $(call arg,NAME) ]; then \
	  echo "make robot-fmus: give URDF=<file> TIP=<link> TASK=<planar|position|pose> NAME=<Name>" >&2; \
	  exit 2; fi
	@$(EKA_FMU) robot --urdf $(call arg,URDF) --tip $(call arg,TIP) --task $(call arg,TASK) \
	  --name $(call arg,NAME) --fmi $(if $(value FMI),$(call arg,FMI),2) \
	  --out $(if $(filter command line,$(origin FMU_DIR)),$(call arg,FMU_DIR),$(if $(filter 3,$(value FMI)),$(FMU3_DIR),$(FMU_DIR)))

# The robot pairs `make fmus` ships, as NAME URDF TIP TASK rows. Their URDFs are ours, written
# from published figures (the sources are cited in each file's comment).
SHIPPED_ROBOTS := Panda packaging/robots/panda.urdf panda_hand_tcp pose \
                  UR5 packaging/robots/ur5.urdf tool0 position
SHIPPED_ROBOT_NAMES := Panda UR5

# Written on every `make fmus` (eka-fmu takes milliseconds), as FMI 2.0 into target/fmu with
# their SSP systems (<Name>System.ssp) and FMI 3.0 into target/fmu3, so that a `make robot-fmus
# NAME=Panda` of someone's own Panda into target/fmu is undone by the next `make fmus`.
shipped-robot-fmus: eka-fmu
	@set -e; set -- $(SHIPPED_ROBOTS); while [ $$# -gt 0 ]; do \
	  $(EKA_FMU) robot --name $$1 --urdf $$2 --tip $$3 --task $$4 --out $(FMU_DIR) --ssp; \
	  $(EKA_FMU) robot --name $$1 --urdf $$2 --tip $$3 --task $$4 --fmi 3 --out $(FMU3_DIR); \
	  shift 4; done

fmus: shipped-robot-fmus

# For the tests that must cover every shipped robot (test_shipped_robots.py).
print-shipped-robots:
	@set -- $(SHIPPED_ROBOTS); while [ $$# -gt 0 ]; do echo "$$1:$$2:$$3:$$4"; shift 4; done
