#!/usr/bin/env bash
# Installs riskseg's C library under PREFIX, as C programs expect it:
#
#   PREFIX/include/riskseg.h
#   PREFIX/lib/libriskseg.so.X.Y.Z        (SONAME libriskseg.so.N)
#   PREFIX/lib/libriskseg.so.N -> libriskseg.so.X.Y.Z
#   PREFIX/lib/libriskseg.so   -> libriskseg.so.N
#   PREFIX/lib/libriskseg.a               (only riskseg_* symbols global)
#   PREFIX/lib/pkgconfig/riskseg.pc
#
#   scripts/install.sh PREFIX
#
# Builds the release library first (cargo build --release -p riskseg), or,
# with RISKSEG_PREBUILT=DIR, installs the libriskseg.so and libriskseg.a
# already built in DIR (tests/c_api.rs does that, inside its own cargo run).
#
# The static library: cargo's libriskseg.a holds riskseg and, with global
# symbols, the Rust standard library and every dependency, which clash with
# another Rust static library in the same program. Its objects are linked
# into one relocatable object (ld -r), every global symbol but riskseg_*
# is made local (objcopy), and the object is the archive's one member. The
# LLVM bitcode sections rustc embeds (.llvmbc, .llvmcmd) are dropped: no C
# toolchain uses them, and binutils' LLVM plugin of an older LLVM aborts on
# them. Needs GNU binutils (ld, objcopy, ar, nm) and objdump or readelf.
set -euo pipefail

die() {
    echo "install.sh: $*" >&2
    exit 1
}

[ $# -eq 1 ] || die "usage: scripts/install.sh PREFIX"
mkdir -p "$1"
prefix=$(cd "$1" && pwd)
root=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)
# The prefix goes into riskseg.pc through sed.
case "$prefix" in
*'|'* | *'&'* | *'\'*) die "PREFIX must not contain |, & or \\" ;;
esac

# The version of Cargo.toml's [package].
version=$(sed -n '/^\[package\]/,/^\[/s/^version *= *"\([^"]*\)".*/\1/p' "$root/Cargo.toml" | head -n 1)
[ -n "$version" ] || die "no version in $root/Cargo.toml"

if [ -n "${RISKSEG_PREBUILT:-}" ]; then
    built=$RISKSEG_PREBUILT
else
    # From the repository, so that its .cargo/config.toml applies.
    (cd "$root" && cargo build --release -p riskseg)
    target=$(cd "$root" && cargo metadata --format-version 1 --no-deps |
        grep -o '"target_directory":"[^"]*"' | sed 's/^"target_directory":"\(.*\)"$/\1/')
    [ -n "$target" ] || die "cargo metadata gave no target directory"
    built=$target/release
fi
so=$built/libriskseg.so
archive=$built/libriskseg.a
[ -f "$so" ] || die "$so does not exist"
[ -f "$archive" ] || die "$archive does not exist"

# The SONAME build.rs gives the shared library.
if command -v objdump > /dev/null; then
    soname=$(objdump -p "$so" | awk '$1 == "SONAME" { print $2 }')
else
    soname=$(readelf -d "$so" | sed -n 's/.*(SONAME).*\[\(.*\)\].*/\1/p')
fi
case "$soname" in
libriskseg.so.*) ;;
*) die "$so has no SONAME libriskseg.so.N (got '$soname')" ;;
esac

work=$(mktemp -d)
trap 'rm -rf "$work"' EXIT

# The static library, with only riskseg_* global.
ld -r --whole-archive "$archive" -o "$work/all.o"
objcopy --remove-section=.llvmbc --remove-section=.llvmcmd \
    --wildcard --keep-global-symbol='riskseg_*' "$work/all.o" "$work/riskseg.o"
others=$(nm -g --defined-only "$work/riskseg.o" | awk 'NF == 3 && $3 !~ /^riskseg_/ { print $3 }')
[ -z "$others" ] || die "global symbols other than riskseg_* left: $(echo "$others" | head -n 5)"
nm -g --defined-only "$work/riskseg.o" | grep -q ' T riskseg_version$' ||
    die "riskseg_version is not defined in the static library"
ar rcs "$work/libriskseg.a" "$work/riskseg.o"

install -d "$prefix/include" "$prefix/lib/pkgconfig"
install -m 644 "$root/include/riskseg.h" "$prefix/include/riskseg.h"
install -m 755 "$so" "$prefix/lib/libriskseg.so.$version"
ln -sfn "libriskseg.so.$version" "$prefix/lib/$soname"
ln -sfn "$soname" "$prefix/lib/libriskseg.so"
install -m 644 "$work/libriskseg.a" "$prefix/lib/libriskseg.a"
sed -e "s|@PREFIX@|$prefix|g" -e "s|@VERSION@|$version|g" "$root/scripts/riskseg.pc.in" |
    grep -v '^#' > "$prefix/lib/pkgconfig/riskseg.pc"
echo "installed riskseg $version ($soname) under $prefix"
