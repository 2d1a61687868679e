# Sourced by the scripts: `phase NAME CMD...` runs CMD and prints "NAME: N.N s" (stderr), so that a
# user sees what the set-up is waiting for and how long each part took.
phase() {
  local name=$1 t0 rc
  shift
  t0=$(date +%s.%N)
  "$@" && rc=0 || rc=$?
  awk -v a="$t0" -v b="$(date +%s.%N)" -v n="$name" -v rc="$rc" \
    'BEGIN { printf "%s: %.1f s%s\n", n, b - a, (rc ? " (failed)" : "") > "/dev/stderr" }'
  return "$rc"
}
