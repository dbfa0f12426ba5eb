# Sourced by scripts/sanitize and scripts/fuzz: the one configuration of a sanitizer build.
#   sanitizer_build DIR SANITIZERS TARGET...
# configures DIR with clang 14, RelWithDebInfo at -O1 -gline-tables-only (line numbers in the
# reports, a fraction of -g's compile time) and VOXRAY_SANITIZE=SANITIZERS, then builds TARGETs.
# An address,undefined build also has VOXRAY_FUZZ=ON: the test suite (scripts/sanitize address)
# and the libFuzzer harnesses (scripts/fuzz) share build-asan/ and its instrumented libraries.
sanitizer_build() {
  local dir=$1 sanitizers=$2 fuzz=OFF flags="-O1 -gline-tables-only -DNDEBUG" start=$SECONDS
  shift 2
  [[ $sanitizers == address,undefined ]] && fuzz=ON
  # A folder configured by another compiler (GCC, before the sanitizer builds moved to clang)
  # cannot be switched in place.
  if [[ -f $dir/CMakeCache.txt ]] && ! grep -q '^CMAKE_CXX_COMPILER:[A-Z]*=.*clang++' "$dir/CMakeCache.txt"; then
    rm -rf "$dir"
  fi
  cmake -S . -B "$dir" -DCMAKE_BUILD_TYPE=RelWithDebInfo -DCMAKE_C_COMPILER=clang -DCMAKE_CXX_COMPILER=clang++ \
        -DCMAKE_CXX_FLAGS_RELWITHDEBINFO="$flags" -DCMAKE_C_FLAGS_RELWITHDEBINFO="$flags" \
        -DVOXRAY_SANITIZE="$sanitizers" -DVOXRAY_FUZZ="$fuzz" >/dev/null
  cmake --build "$dir" -j"$(nproc 2>/dev/null || echo 2)" --target "$@"
  echo "sanitizer_build: $dir ($sanitizers) configured and built in $((SECONDS - start)) s" >&2
}
