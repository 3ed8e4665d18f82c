# The native C API for C and C++ users, installed the usual way. Included by the top-level
# Makefile (which defines LIB and the `lib` target).
#
#   make install   PREFIX=<dir>  (default /usr/local; DESTDIR stages as usual)
#     $(INCLUDEDIR)/ekf_allocator.h
#     $(INCLUDEDIR)/ekf_allocator.hpp          the header-only C++17 wrapper (docs/robot-api.md)
#     $(LIBDIR)/libekf_allocator.so.<version>, with the soname link libekf_allocator.so.0.<minor>
#                                              (set by build.rs) and libekf_allocator.so for -l
#     $(LIBDIR)/pkgconfig/ekf_allocator.pc     pkg-config --cflags --libs ekf_allocator
#     $(LIBDIR)/cmake/ekf_allocator/           find_package(ekf_allocator), which defines the
#                                              imported target ekf_allocator::ekf_allocator
#   make uninstall PREFIX=<dir>  removes exactly these files (and the cmake/ekf_allocator
#                                directory), leaving the directories other packages share.

PREFIX     ?= /usr/local
LIBDIR     ?= $(PREFIX)/lib
INCLUDEDIR ?= $(PREFIX)/include
DESTDIR    ?=
VERSION    := $(shell sed -n 's/^version = "\(.*\)"/\1/p' Cargo.toml | head -1)
REALNAME   := libekf_allocator.so.$(VERSION)
CMAKE_PKG  := $(LIBDIR)/cmake/ekf_allocator
INSTALL_TEMPLATES := packaging/install
# Every file install writes; uninstall removes this list.
INSTALLED = $(INCLUDEDIR)/ekf_allocator.h $(INCLUDEDIR)/ekf_allocator.hpp \
  $(LIBDIR)/$(REALNAME) $(LIBDIR)/libekf_allocator.so \
  $(LIBDIR)/$(call soname) $(LIBDIR)/pkgconfig/ekf_allocator.pc \
  $(CMAKE_PKG)/ekf_allocatorConfig.cmake $(CMAKE_PKG)/ekf_allocatorConfigVersion.cmake
# The soname the library carries (build.rs sets it), read from the built file.
soname = $(shell readelf -d $(LIB) 2>/dev/null | sed -n 's/.*Library soname: \[\(.*\)\].*/\1/p')
SUBST = sed -e 's|@PREFIX@|$(PREFIX)|g' -e 's|@LIBDIR@|$(LIBDIR)|g' -e 's|@INCLUDEDIR@|$(INCLUDEDIR)|g' \
  -e 's|@VERSION@|$(VERSION)|g' -e 's|@REALNAME@|$(REALNAME)|g' -e 's|@SONAME@|$(call soname)|g'

.PHONY: install uninstall

install: lib
	@test -n "$(call soname)" || { echo "$(LIB) has no soname (build.rs sets it on Linux)" >&2; exit 1; }
	install -d $(DESTDIR)$(INCLUDEDIR) $(DESTDIR)$(LIBDIR)/pkgconfig $(DESTDIR)$(CMAKE_PKG)
	install -m 644 include/ekf_allocator.h $(DESTDIR)$(INCLUDEDIR)/ekf_allocator.h
	install -m 644 include/ekf_allocator.hpp $(DESTDIR)$(INCLUDEDIR)/ekf_allocator.hpp
	install -m 755 $(LIB) $(DESTDIR)$(LIBDIR)/$(REALNAME)
	ln -sfn $(REALNAME) $(DESTDIR)$(LIBDIR)/$(call soname)
	ln -sfn $(call soname) $(DESTDIR)$(LIBDIR)/libekf_allocator.so
	$(SUBST) $(INSTALL_TEMPLATES)/ekf_allocator.pc.in > $(DESTDIR)$(LIBDIR)/pkgconfig/ekf_allocator.pc
	$(SUBST) $(INSTALL_TEMPLATES)/ekf_allocatorConfig.cmake.in > $(DESTDIR)$(CMAKE_PKG)/ekf_allocatorConfig.cmake
	$(SUBST) $(INSTALL_TEMPLATES)/ekf_allocatorConfigVersion.cmake.in > $(DESTDIR)$(CMAKE_PKG)/ekf_allocatorConfigVersion.cmake
	@# The dynamic loader's cache knows a new library in a system directory only after ldconfig.
	@if [ -z "$(DESTDIR)" ] && [ "$$(id -u)" = 0 ] && command -v ldconfig >/dev/null; then \
	  case "$(LIBDIR)" in /usr/lib|/usr/local/lib|/usr/lib64|/usr/local/lib64) ldconfig ;; esac; fi

# The soname link is found from the installed file when the build tree has gone.
uninstall:
	rm -f $(addprefix $(DESTDIR),$(filter-out $(LIBDIR)/,$(INSTALLED))) \
	  $$(find $(DESTDIR)$(LIBDIR) -maxdepth 1 -name 'libekf_allocator.so.*' -type l -lname '$(REALNAME)' 2>/dev/null)
	@if [ -d $(DESTDIR)$(CMAKE_PKG) ]; then rmdir --ignore-fail-on-non-empty $(DESTDIR)$(CMAKE_PKG); fi

# tests/python/test_install.py builds the quickstart through pkg-config: a fresh Debian machine
# may lack it (apt-get only when it is missing).
.PHONY: pkg-config-tool
pkg-config-tool:
	@command -v pkg-config >/dev/null || { apt-get update -qq && apt-get install -y -qq pkg-config; }

pytest: | pkg-config-tool
