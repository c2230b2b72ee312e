#!/usr/bin/env bash
# Runs a command as an MPI job for ctest:
#   mpi_run.sh NP COMMAND...                     passes if the job exits 0
#   mpi_run.sh NP --fails PATTERN COMMAND...     passes if the job exits non-zero, within
#                                                the timeout, printing PATTERN (grep -E)
# Exits 77 (ctest: skipped) with a message when mpirun is absent. Runs as root when it
# must (CI runs as root): Open MPI refuses that unless told. A job that hangs is killed
# after IWM_MPI_TIMEOUT_S seconds (default 120) and fails the test.
set -uo pipefail
np="$1"
shift
pattern=""
if [ "${1:-}" = "--fails" ]; then
  pattern="$2"
  shift 2
fi
if ! command -v mpirun >/dev/null 2>&1; then
  echo "mpi_run.sh: mpirun not found (apt-get install openmpi-bin): skipping"
  exit 77
fi
if [ "$(id -u)" -eq 0 ]; then
  export OMPI_ALLOW_RUN_AS_ROOT=1 OMPI_ALLOW_RUN_AS_ROOT_CONFIRM=1
fi
timeout_s="${IWM_MPI_TIMEOUT_S:-120}"
log="$(mktemp)"
trap 'rm -f "$log"' EXIT
start=$SECONDS
timeout --kill-after=10 "$timeout_s" mpirun -np "$np" --oversubscribe "$@" >"$log" 2>&1
code=$?
cat "$log"
# 124, or 137 after --kill-after; a job whose rank died of SIGKILL also exits 137, hence the
# clock.
if [ "$code" -eq 124 ] || { [ "$code" -eq 137 ] && [ $((SECONDS - start)) -ge "$timeout_s" ]; }; then
  echo "mpi_run.sh: the job did not end within ${timeout_s} s (a rank hangs)"
  exit 1
fi
if [ -z "$pattern" ]; then
  exit "$code"
fi
if [ "$code" -eq 0 ]; then
  echo "mpi_run.sh: the job was expected to fail and exited 0"
  exit 1
fi
if ! grep -Eq -- "$pattern" "$log"; then
  echo "mpi_run.sh: the job failed (exit $code) without printing '$pattern'"
  exit 1
fi
echo "mpi_run.sh: the job failed as expected (exit $code)"
