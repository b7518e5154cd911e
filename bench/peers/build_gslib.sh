#!/usr/bin/env bash
# Build gslib (Nek5000/gslib, MIT) without MPI as a shared library, for the findpts peer of
# bench/bench_gslib.py.  Nothing built here goes into the hexmap package.
#
#   git clone https://github.com/Nek5000/gslib /path/to/gslib
#   bash bench/peers/build_gslib.sh /path/to/gslib [CACHE_DIR]
#
# CACHE_DIR (default $HEXMAP_GSLIB_DIR, else ~/.cache/hexmap-bench/gslib) receives
# lib/libgs.so, include/ and SOURCE (the commit built).  The checkout is not written to:
# its files are copied to CACHE_DIR/build and made there (gslib's Makefile writes config.h
# and objects into the tree it runs in).  CFLAGS defaults to gslib's own -O2, plus -fPIC.
set -euo pipefail
src=${1:?usage: build_gslib.sh GSLIB_CHECKOUT [CACHE_DIR]}
cache=${2:-${HEXMAP_GSLIB_DIR:-$HOME/.cache/hexmap-bench/gslib}}
[ -f "$src/src/findpts.c" ] || { echo "not a gslib checkout: $src (no src/findpts.c)" >&2; exit 2; }
src=$(cd "$src" && pwd)
mkdir -p "$cache"
cache=$(cd "$cache" && pwd)
rm -rf "$cache/build" "$cache/lib" "$cache/include"
mkdir -p "$cache/build"
cp -R "$src/Makefile" "$src/src" "$cache/build/"
cc=${CC:-gcc}
cflags="${CFLAGS:--O2} -fPIC"
# MPI=0: serial comm (comm_init takes a dummy int); SHARED=1 STATIC=0: lib/libgs.so.
# Exported names carry gslib's default prefix: gslib_findpts_setup_3, gslib_findpts_3, ...
make -C "$cache/build" MPI=0 CC="$cc" CFLAGS="$cflags" STATIC=0 SHARED=1 \
     DESTDIR="$cache" lib install
syms=$(nm -D --defined-only "$cache/lib/libgs.so")
for sym in gslib_findpts_setup_3 gslib_findpts_3 gslib_findpts_eval_3 gslib_findpts_free_3; do
    grep -q " T $sym\$" <<< "$syms" || { echo "libgs.so lacks $sym (prefix changed?)" >&2; exit 3; }
done
{
    echo "source: $src"
    echo "commit: $(git -C "$src" rev-parse HEAD 2>/dev/null || echo unknown)"
    echo "cc: $($cc --version | head -1)"
    echo "cflags: $cflags"
} > "$cache/SOURCE"
echo "built $cache/lib/libgs.so"
cat "$cache/SOURCE"
