#!/bin/bash
# jobs/slurm.sh: run mcwave scenes under SLURM over as many time slots as they need.
#
# Usage (from the directory where the results should go: a scene's [output] path is
# relative to the job's working directory, which is the directory sbatch was run from):
#
#     sbatch jobs/slurm.sh SCENE.toml [MORE.toml ...]
#     sbatch jobs/slurm.sh --checkpoint-every 600 SCENE.toml   # options go to `mcwave run`
#
# Each slot runs one job step, `mcwave run --resume --max-time T ARGS...`, where T is the
# time left in the slot minus a safety margin. Then:
#   * mcwave exits 0 (every scene complete): the script exits 0, the job is done.
#   * mcwave exits 3 (stopped cleanly at --max-time or on a stop signal, a checkpoint has
#     been written): the script requeues the job (`scontrol requeue $SLURM_JOB_ID`; it keeps
#     its id and, with --open-mode=append, its log file) and exits 0. The next slot runs this
#     script again, and --resume continues from the checkpoint; the final result is bitwise
#     identical to an uninterrupted run, whatever the number of ranks.
#   * anything else (2: bad input or a failed run; 1 or other: a crash): the script exits
#     with that code and does not requeue, since the error would only recur.
# The scheduler's warning signal (--signal=B:TERM@... below) reaches this batch shell only;
# it is forwarded to the job step, which stops at the next block boundary and exits 3.
# Edit the #SBATCH lines below for your cluster (a line starting `##SBATCH` is inactive).
#
# Exit codes of this script:
#   0  done, or stopped cleanly and requeued
#   2  bad usage or a bad MCWAVE_* value below (one line on stderr), or mcwave's own 2
#   3  stopped cleanly with a checkpoint but NOT requeued: the requeue command failed, the
#      job is not under SLURM, or MCWAVE_MAX_REQUEUES was reached. Run this script (or
#      sbatch it) again to continue.
#   other: mcwave's (or the launcher's) exit code, not requeued
#
# Environment variables (unset or empty: the default). Commands are split at whitespace,
# without any quoting:
#   MCWAVE                 the mcwave command (default: `mcwave` on PATH; e.g. the venv's
#                          /path/to/mcwave/.venv/bin/mcwave, or "python -m mcwave")
#   MCWAVE_LAUNCH          the MPI launcher put in front of it (default under SLURM: `srun`,
#                          which starts --ntasks ranks; outside SLURM: none, one process).
#                          E.g. "srun --mpi=pmi2" (if your MPI needs it), "mpirun -n 2",
#                          or "none" for no launcher.
#   MCWAVE_SLOT_SECONDS    length of this slot in seconds (default: the time left to the job,
#                          from SLURM_JOB_END_TIME or `squeue`, else the --time line below)
#   MCWAVE_MARGIN_SECONDS  safety margin in seconds (default 600): --max-time is the slot
#                          minus this. It must cover mcwave's start-up (MPI, numba's cache),
#                          one block and the final write of the result file.
#   MCWAVE_REQUEUE         the requeue command; the job id is appended when SLURM_JOB_ID is
#                          set (default: `scontrol requeue`); tests/test_slurm.py
#                          sets a stub.
#   MCWAVE_MAX_REQUEUES    do not requeue once SLURM_RESTART_COUNT reaches this (default 50):
#                          a guard against a job that makes no progress slot after slot.
#
# Signals: TERM (and INT, HUP, USR1, USR2, XCPU) to this shell are forwarded to the job
# step as SIGTERM; then the script waits for the step and acts on its exit code as above.
# A SIGTERM that lands in the interpreter's first milliseconds, before mcwave notes signals,
# kills the step with 143 (128 + 15) before it writes anything: after a forwarded signal
# that counts as a clean stop too. `scancel` also sends SIGTERM: mcwave stops cleanly with
# a checkpoint and the script asks for a requeue, which Slurm may refuse for a job it is
# cancelling (depending on its version). If the job shows up pending again, `scancel` it
# once more: a pending job is simply removed.
#
# The #SBATCH lines must stay above the first command of the script.
#SBATCH --job-name=mcwave
# MPI ranks (srun starts this many mcwave processes); one core each:
#SBATCH --ntasks=4
#SBATCH --cpus-per-task=1
# Length of one slot, within your partition's limit. The job is requeued until its scenes
# are complete, so a short slot (that starts sooner) is fine:
#SBATCH --time=08:00:00
# Allow `scontrol requeue`, and keep one log across the requeued runs:
#SBATCH --requeue
#SBATCH --open-mode=append
#SBATCH --output=mcwave-%x-%j.out
# Send SIGTERM to this batch shell 300 s before the slot ends (Slurm may send it up to a
# minute earlier). A backstop for --max-time: keep it below MCWAVE_MARGIN_SECONDS, and
# above the time of one block plus the final write.
#SBATCH --signal=B:TERM@300
# Site specific, enable as needed:
##SBATCH --partition=compute
##SBATCH --account=myproject
##SBATCH --mem-per-cpu=4G

set -u

say() { printf 'slurm.sh: %s\n' "$*" >&2; }
die() { say "error: $*"; exit 2; }

# Seconds in a Slurm time ("M", "M:S", "H:M:S", "D-H", "D-H:M", "D-H:M:S", as --time and
# squeue's %L write them) on stdout; fails on anything else (UNLIMITED, INVALID, ...).
slurm_seconds() {
    local d=0 h=0 m=0 s=0
    if [[ $1 =~ ^([0-9]+)-([0-9]+)(:([0-9]+)(:([0-9]+))?)?$ ]]; then
        d=${BASH_REMATCH[1]} h=${BASH_REMATCH[2]} m=${BASH_REMATCH[4]:-0} s=${BASH_REMATCH[6]:-0}
    elif [[ $1 =~ ^([0-9]+)(:([0-9]+)(:([0-9]+))?)?$ ]]; then
        if [[ -n ${BASH_REMATCH[5]} ]]; then
            h=${BASH_REMATCH[1]} m=${BASH_REMATCH[3]} s=${BASH_REMATCH[5]}
        elif [[ -n ${BASH_REMATCH[3]} ]]; then
            m=${BASH_REMATCH[1]} s=${BASH_REMATCH[3]}
        else
            m=${BASH_REMATCH[1]}
        fi
    else
        return 1
    fi
    # 10#: "08" is decimal eight, not a bad octal number
    echo $(( ((10#$d * 24 + 10#$h) * 60 + 10#$m) * 60 + 10#$s ))
}

# The non-negative integer in the environment variable named $1 (default $2), a number of
# $3, on stdout; exits 2 with one line for anything else.
whole_number() {
    local value=${!1:-$2}
    [[ $value =~ ^[0-9]+$ ]] || die "$1: expected a whole number of $3, got '$value'"
    echo $(( 10#$value ))
}

# ---- the stop signals: note them, forward them to the job step once it runs

step=""        # pid of the job step (the launcher, or mcwave itself), once started
stop=""        # the first stop signal this shell received
signals=0      # how many it received
# shellcheck disable=SC2329  # called by the traps below
forward() {
    [[ -n $stop ]] || stop=$1
    signals=$(( signals + 1 ))
    say "received SIG$1; forwarding SIGTERM to the job step"
    if [[ -n $step ]]; then
        kill -TERM "$step" 2>/dev/null || true   # it may have just ended: nothing to stop
    fi
}
for sig in TERM INT HUP USR1 USR2 XCPU; do
    # shellcheck disable=SC2064  # $sig is meant to expand now
    trap "forward $sig" "$sig"
done

# ---- the arguments and the environment

(( $# > 0 )) || die "usage: sbatch jobs/slurm.sh [MCWAVE-RUN-OPTIONS] SCENE.toml [MORE.toml ...]"

read -r -a mcwave <<< "${MCWAVE:-mcwave}"
(( ${#mcwave[@]} > 0 )) || die "MCWAVE: empty command"

job_id=${SLURM_JOB_ID:-}
if [[ -n ${MCWAVE_LAUNCH:-} ]]; then
    launch_text=$MCWAVE_LAUNCH
elif [[ -n $job_id ]]; then
    launch_text=srun
else
    launch_text=none
fi
launch=()
[[ $launch_text == none ]] || read -r -a launch <<< "$launch_text"

read -r -a requeue <<< "${MCWAVE_REQUEUE:-scontrol requeue}"
(( ${#requeue[@]} > 0 )) || die "MCWAVE_REQUEUE: empty command"
max_requeues=$(whole_number MCWAVE_MAX_REQUEUES 50 requeues) || exit 2
restarts=${SLURM_RESTART_COUNT:-0}
[[ $restarts =~ ^[0-9]+$ ]] || restarts=0

# The slot: MCWAVE_SLOT_SECONDS, else the time left to this job (SLURM_JOB_END_TIME, set
# by recent Slurm versions, or squeue), else this script's own --time line.
if [[ -n ${MCWAVE_SLOT_SECONDS:-} ]]; then
    slot=$(whole_number MCWAVE_SLOT_SECONDS 0 seconds) || exit 2
    slot_from=MCWAVE_SLOT_SECONDS
elif [[ ${SLURM_JOB_END_TIME:-} =~ ^[0-9]+$ ]] && (( SLURM_JOB_END_TIME > 0 )); then
    slot=$(( SLURM_JOB_END_TIME - $(date +%s) ))
    slot_from=SLURM_JOB_END_TIME
elif [[ -n $job_id ]] && command -v squeue >/dev/null &&
        slot=$(slurm_seconds "$(squeue -h -j "$job_id" -o %L 2>/dev/null)"); then
    slot_from="squeue's time left"
elif slot=$(slurm_seconds "$(sed -n 's/^#SBATCH --time=\([^ ]*\).*/\1/p' "$0" 2>/dev/null | head -n 1)"); then
    slot_from="the #SBATCH --time line"
else
    slot=28800
    slot_from="the built-in default"
fi
margin=$(whole_number MCWAVE_MARGIN_SECONDS 600 seconds) || exit 2
max_time=$(( slot - margin ))
(( max_time > 0 )) || die "the slot ($slot s, from $slot_from) leaves no time after the" \
    "safety margin MCWAVE_MARGIN_SECONDS=$margin s"

command -v "${mcwave[0]}" >/dev/null || die "${mcwave[0]}: command not found (see MCWAVE)"
if (( ${#launch[@]} > 0 )); then
    command -v "${launch[0]}" >/dev/null || die "launcher ${launch[0]}: command not found (see MCWAVE_LAUNCH)"
fi

# ---- after the step: requeue (exit 0), or say how to continue (exit 3)

requeue_and_exit() {
    if [[ -z $job_id && -z ${MCWAVE_REQUEUE:-} ]]; then
        say "not under SLURM, not requeued: run this script again to continue"
        exit 3
    fi
    if (( restarts >= max_requeues )); then
        say "not requeued: already restarted $restarts times (MCWAVE_MAX_REQUEUES=$max_requeues);" \
            "check the progress, then sbatch this script again to continue"
        exit 3
    fi
    say "stopped cleanly with a checkpoint; requeueing: ${requeue[*]} $job_id"
    if "${requeue[@]}" ${job_id:+"$job_id"}; then
        exit 0
    fi
    say "the requeue failed: sbatch this script again to continue from the checkpoint"
    exit 3
}

if [[ -n $stop ]]; then      # the slot ended before the step started: nothing to lose
    say "SIG$stop before the job step started"
    requeue_and_exit
fi

# ---- the job step

say "job ${job_id:-(not SLURM)}, restart $restarts: slot $slot s (from $slot_from)," \
    "margin $margin s: --max-time $max_time"
cmd=(${launch[@]+"${launch[@]}"} "${mcwave[@]}" run --resume --max-time "$max_time" "$@")
say "running: ${cmd[*]}"
"${cmd[@]}" &
step=$!
[[ -z $stop ]] || kill -TERM "$step" 2>/dev/null   # a signal between the check and here

# Wait for the step. A trapped signal makes `wait` return early (with 128+signal) while the
# step still runs, so wait again after one; the step's status is kept until it is waited
# for (an older bash answers 127 to a second wait for a status already reported).
rc=""
while :; do
    seen=$signals
    wait "$step" 2>/dev/null
    got=$?
    if [[ -n $rc && $got == 127 ]]; then
        break                         # the earlier answer was the step's own status
    fi
    rc=$got
    (( signals != seen )) || break    # no signal arrived during this wait: rc is the step's
done
step=""    # it has ended: a later signal (Slurm's, after the requeue) must not reach its pid

case $rc in
    0)
        say "complete"
        exit 0 ;;
    3)
        requeue_and_exit ;;
    143)
        # 128 + SIGTERM: the forwarded signal landed in the interpreter's first milliseconds,
        # before mcwave could note it; nothing was written, so resuming loses nothing
        if [[ -n $stop ]]; then
            say "the job step was killed by the forwarded SIGTERM during its start-up"
            requeue_and_exit
        fi ;;
    *) ;;
esac
say "mcwave exited with code $rc: not requeued (see the error above)"
exit "$rc"
