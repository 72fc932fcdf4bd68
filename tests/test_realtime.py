"""The servo loop on the wall clock (hapgen_servo --realtime) against the robot process
(hapgen_robot_sim): behaviour, not timings.  The control thread allocates nothing after
start-up (counted by the executable's malloc hooks); lost, late and missing samples and a
killed robot process end in the safe stop with the reason; the real-time run of a scene
agrees with the simulated-time run within what the clock explains.

The runs are short (2-3 s).  The machine running the tests may be loaded, so the jitter
limit and the sample timeout are loosened where a test is not about them: a 2 ms hiccup
of a shared core is not what these tests check."""
import json
import os
import re
import signal
import subprocess
import time

import numpy as np
import pytest

from hapgen.runtime import scene

# each test has the machine to itself when the suite runs on parallel workers (conftest.py)
pytestmark = pytest.mark.real_clock

LOOSE = {"safety.jitter_limit": 0.05, "realtime.sample_timeout": 0.05, "safety.watchdog": 0.05}


@pytest.fixture(scope="module")
def servo():
    # builds hapgen_robot_sim too (a dependency of hapgen_servo)
    return scene.build_servo(target=scene.SERVO_TARGET)


# A tick woken this much later than its deadline, or more than this fraction of the
# deadlines missed, before the time a test's fault starts is the machine's doing (another
# tenant of a virtual machine, a loaded host), not the loop's: the run is repeated, up to
# three times, and the test skipped, saying so, if the machine never leaves the loop alone
# that long.  (A few missed deadlines are usual on a virtual machine; the tests allow them.)
CALM_LATE = 0.005       # s
CALM_MISSED = 0.02
PERIOD = 1e-3           # s: these tests run the loop at 1 kHz


def _ticks(timing_csv):
    """The timing log, and each tick's wake-up time (s from the first).  The tick numbers
    run on over missed deadlines; a tick woken k periods late has skipped k of them."""
    t = np.genfromtxt(timing_csv, delimiter=",", names=True)
    return t, np.cumsum(t["periods"])


def _disturbance(timing_csv, until):
    """What disturbed the loop before ``until`` s (None: nothing): the latest wake-up, or
    the deadlines missed (the loop's overruns)."""
    if not timing_csv.exists():
        return None
    t, when = _ticks(timing_csv)
    late = t["lates"][when < until]
    if late.size and late.max() > CALM_LATE:
        return f"a tick woke {late.max() * 1e3:.1f} ms late"
    missed = int(np.floor(late / PERIOD).sum())
    if missed > CALM_MISSED * (late.size + missed):
        return f"{missed} of {late.size + missed} deadlines missed"
    return None


def run(servo, tmp_path, realtime=True, calm_until=np.inf, **keys):
    cfg = {"duration": 2, "log": str(tmp_path / "log.csv"),
           "realtime.timing_log": str(tmp_path / "timing.csv"), **keys}
    path = tmp_path / "servo.cfg"
    path.write_text("".join(f"{k} = {v}\n" for k, v in cfg.items()))
    args = [str(servo), str(path)] + (["--realtime"] if realtime else [])
    for _ in range(3 if realtime else 1):
        p = subprocess.run(args, capture_output=True, text=True, timeout=60)
        lines = p.stdout.strip().splitlines()
        summary = json.loads(lines[-1]) if lines else None
        data = np.genfromtxt(cfg["log"], delimiter=",", names=True)
        why = _disturbance(tmp_path / "timing.csv", calm_until) if realtime else None
        if why is None:
            return p, summary, data
    pytest.skip(f"in three real-time runs this machine disturbed the 1 kHz loop ({why}, "
                f"last run) before t = {min(calm_until, cfg['duration'])} s")


def test_control_thread_does_not_allocate_after_start_up(servo, tmp_path):
    p, s, _ = run(servo, tmp_path, **LOOSE)
    assert s is not None, p.stderr
    rt = s["realtime"]
    assert rt["ticks"] > 1000
    # the counter is live in that thread: start-up (the grants' text) allocated there
    assert rt["allocations_startup"] > 0
    assert rt["allocations"] == 0, s


def test_refused_memory_locking_and_real_time_class_are_reported_and_the_run_goes_on(
        servo, tmp_path):
    """A system that refuses mlockall and SCHED_FIFO (here: limits of 0 on locked memory and
    real-time priority, and as root the two capabilities dropped from the bounding set, so
    the executable really is refused): both processes say so plainly on stderr, the summary
    records it, and the run completes."""
    import shutil
    if not shutil.which("prlimit") or (os.geteuid() == 0 and not shutil.which("setpriv")):
        pytest.skip("needs prlimit (and setpriv as root) from util-linux")
    drop = (["setpriv", "--bounding-set=-ipc_lock,-sys_nice"] if os.geteuid() == 0 else [])
    if drop and subprocess.run(drop + ["true"], capture_output=True).returncode != 0:
        pytest.skip("root here cannot drop capabilities (no CAP_SETPCAP): nothing refuses it")
    cfg = {"duration": 1, "log": str(tmp_path / "log.csv"),
           "realtime.timing_log": str(tmp_path / "timing.csv"), **LOOSE}
    path = tmp_path / "servo.cfg"
    path.write_text("".join(f"{k} = {v}\n" for k, v in cfg.items()))
    p = subprocess.run(drop + ["prlimit", "--memlock=0:0", "--rtprio=0:0", str(servo), str(path),
                               "--realtime"], capture_output=True, text=True, timeout=60)
    s = json.loads(p.stdout.strip().splitlines()[-1])
    assert p.returncode == 0 and s["status"] == "ok", (p.stderr, s)
    for who in ("hapgen_servo", "hapgen_robot_sim"):
        assert f"{who}: mlockall refused" in p.stderr and "running anyway" in p.stderr, p.stderr
        assert f"{who}: SCHED_OTHER: SCHED_FIFO refused" in p.stderr, p.stderr
    assert s["realtime"]["mlock"].startswith("refused") and "refused" in s["realtime"]["sched"]


def test_a_few_lost_samples_are_tolerated(servo, tmp_path):
    p, s, _ = run(servo, tmp_path, calm_until=1.0, **LOOSE, **{"fault.drop_samples_at": 1.0,
                                               "fault.drop_samples": 2, "realtime.max_lost": 2})
    assert p.returncode == 0 and s["status"] == "ok", (p.stderr, s)
    assert s["realtime"]["lost_samples"] == 2


def test_dropped_samples_stop_the_robot_at_the_next_sample(servo, tmp_path):
    """5 samples dropped from t = 1 s, realtime.max_lost = 2: the stop comes with the first
    sample after the gap (t = 1.005 s of the robot's clock), naming the gap."""
    p, s, d = run(servo, tmp_path, calm_until=1.0, **LOOSE,
                  **{"fault.drop_samples_at": 1.0, "fault.drop_samples": 5,
                     "realtime.max_lost": 2})
    assert p.returncode == 3, (p.stderr, s)
    assert re.search(r"lost samples: 5 in a row \(seq 1000 to 1004\)", s["reason"]), s["reason"]
    assert s["t_end"] == pytest.approx(1.005, abs=1e-9)
    taus = np.stack([d[f"tau{i}N_m"] for i in range(1, 7)], axis=1)
    assert (taus[-1] == 0).all()            # the safe stop's zero torque was commanded


@pytest.mark.parametrize("fault", [{"fault.drop_samples_at": 1.0, "fault.drop_samples": -1},
                                   {"fault.delay_samples_at": 1.0, "fault.delay_samples_by": 0.1}],
                         ids=["silent", "delayed"])
def test_missing_or_late_samples_stop_within_the_timeout(servo, tmp_path, fault):
    """No sample after t = 1 s, or every sample from then on 100 ms late: the stop is a
    late sample, detected at the first tick past realtime.sample_timeout (20 ms), i.e.
    within the timeout plus the longest period the loop actually had."""
    # the robot's watchdog (5 ms by default) loosened too: a hiccup of a loaded machine
    # between two torque commands is not what this test is about
    p, s, d = run(servo, tmp_path, calm_until=1.0,
                  **{"safety.jitter_limit": 0.05, "safety.watchdog": 0.05,
                     "realtime.sample_timeout": 0.02, **fault})
    assert p.returncode == 3, (p.stderr, s)
    m = re.search(r"late sample: the newest \(seq (\d+)\) is ([\d.]+) ms old", s["reason"])
    assert m, s["reason"]
    assert int(m.group(1)) == 999                     # the last sample before the fault
    age = float(m.group(2)) * 1e-3
    assert 0.02 < age <= 0.02 + s["realtime"]["period_s_max"] + 1e-5
    assert d["ts"][-1] == pytest.approx(0.999, abs=1e-9)


def _stale_after(timing_csv, t0):
    """Of the ticks from ``t0`` s on that woke on time (< 0.2 ms late), how many, and the
    fraction of them whose newest sample was more than a period old (a sample missed)."""
    t, when = _ticks(timing_csv)
    on_time = (when >= t0) & (t["lates"] < 2e-4)
    return on_time.sum(), np.mean(t["sample_ages"][on_time] > PERIOD)


def test_link_delay_shorter_than_the_phase_runs_on(servo, tmp_path):
    """Every sample from t = 0.5 s sent 0.1 ms late: it still arrives before the controller
    wakes (realtime.phase = 0.25 of the period after the sample's schedule), so the run
    goes on and nearly every tick that woke on time has its new sample: no more than 5 %
    more missed than in the same run without the delay, made just before.  (The delay
    leaves the robot process 0.15 ms of its 0.25 ms margin, so its own hiccups on a loaded
    machine miss a few more: 0.3 -> 1.8 % seen here.  A delay past the phase makes every
    sample a period late, 1.25 ms of loop delay in all: the wrist's orientation loop then
    chatters and the torque monitor stops the display - a stop with a reason too.)"""
    (tmp_path / "plain").mkdir()
    (tmp_path / "delayed").mkdir()
    run(servo, tmp_path / "plain", **LOOSE)
    p, s, _ = run(servo, tmp_path / "delayed", **LOOSE, **{"fault.delay_samples_at": 0.5,
                                                           "fault.delay_samples_by": 0.0001})
    assert p.returncode == 0 and s["status"] == "ok", (p.stderr, s)
    assert s["realtime"]["lost_samples"] == 0
    n, stale = _stale_after(tmp_path / "delayed" / "timing.csv", 0.55)
    n0, stale0 = _stale_after(tmp_path / "plain" / "timing.csv", 0.55)
    assert n > 500 and n0 > 500, (n, n0)
    assert stale <= stale0 + 0.05, (stale, stale0)


def test_killed_robot_process_is_detected(servo, tmp_path):
    cfg = tmp_path / "servo.cfg"
    cfg.write_text(f"duration = 6\nlog = {tmp_path / 'log.csv'}\n"
                   f"realtime.timing_log = {tmp_path / 'timing.csv'}\n"
                   "safety.jitter_limit = 0.05\nrealtime.sample_timeout = 0.05\n"
                   "safety.watchdog = 0.05\n")
    proc = subprocess.Popen([str(servo), str(cfg), "--realtime"], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)
    pid = None
    for line in proc.stderr:
        m = re.search(r"robot process .* pid (\d+)", line)
        if m:
            pid = int(m.group(1))
            break
    assert pid, "the servo loop did not report its robot process"
    time.sleep(1.0)
    os.kill(pid, signal.SIGKILL)
    out, err = proc.communicate(timeout=30)
    s = json.loads(out.strip().splitlines()[-1])
    assert proc.returncode == 3, (err, s)
    assert re.search(r"robot process \d+ died: killed by signal 9|robot peer gone", s["reason"]), s
    assert s["t_end"] < 3.0                 # stopped near the kill, not at the end


def test_robot_process_cuts_power_when_the_controller_dies(servo, tmp_path):
    """--robot PORT: the robot process started alone; the controller killed: the robot's
    watchdog (safety.watchdog) cuts the power and it ends itself after realtime.peer_timeout."""
    cfg = tmp_path / "servo.cfg"
    cfg.write_text(f"duration = 6\nlog = {tmp_path / 'log.csv'}\nsafety.jitter_limit = 0.05\n"
                   f"realtime.timing_log = {tmp_path / 'timing.csv'}\n"
                   "realtime.sample_timeout = 0.05\nrealtime.peer_timeout = 0.3\n"
                   "safety.watchdog = 0.05\n")   # a hiccup of the machine is not the death
    robot = subprocess.Popen([str(servo.parent / "hapgen_robot_sim"), str(cfg)],
                             stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    port = int(re.search(r":(\d+)", robot.stdout.readline()).group(1))
    ctrl = subprocess.Popen([str(servo), str(cfg), "--realtime", "--robot", str(port)],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    time.sleep(1.0)
    ctrl.kill()
    ctrl.communicate()
    _, err = robot.communicate(timeout=10)
    assert robot.returncode == 0, err
    assert "no command for realtime.peer_timeout" in err
    m = re.search(r"ended \(.*\) at t = ([\d.]+) s", err)
    assert m and float(m.group(1)) < 3.0, err


def test_realtime_and_simulated_time_runs_agree(servo, tmp_path):
    """The same scene (the torus display, the hand pulling round it) in simulated and in
    real time.  What the clock changes: the torques reach the plant later (realtime.phase
    = 0.25 of a period, plus the lateness of the wake-up and the read-to-write latency,
    rounded up to a plant step), and the controller differentiates over the measured
    periods.  The scene is sensitive to that (stick-slip of the joints' Coulomb friction:
    a 0.3 ms delay alone moves the handle by up to ~5 mm after 2 s), so the bound is the
    spread of simulated-time runs whose only difference is a transport delay over the
    range this run's clock produced (plant.command_delay from 0.2 ms to the 99.9th
    percentile of the measured delay, which a loaded machine raises): at every instant
    the real-time run is no farther from the nearest of them than they are from each
    other at their farthest.  The normal error, which the controller holds, agrees to
    10 % rms."""
    # friction compensation on the speed estimate: the default "stick" band switches at one
    # encoder count per *measured* period, so in real time the period jitter itself (not
    # only the delay) decides when it switches, which no transport delay reproduces
    keys = {"duration": 3, "robot.friction_comp_mode": "speed", **LOOSE}
    period = 1.0 / 1000                                   # the torus scene's controller rate
    step = 1.0 / 10000                                    # its plant step
    (tmp_path / "rt").mkdir()
    p1, s1, d1 = run(servo, tmp_path / "rt", **keys)          # a calm run (see run())
    assert p1.returncode == 0, (p1.stderr, s1)
    timing = np.genfromtxt(tmp_path / "rt" / "timing.csv", delimiter=",", names=True)
    delay = 0.25 * period + timing["lates"] + timing["latencys"]
    d_hi = max(np.ceil(np.quantile(delay, 0.999) / step) * step, 0.0004)
    if d_hi >= period:     # plant.command_delay must stay under one controller period
        pytest.skip(f"this machine's clock delayed the torques by {d_hi * 1e3:.1f} ms (99.9th "
                    "percentile), more than plant.command_delay represents (< one period)")
    runs = []
    for d in sorted({0.0, 0.0002, 0.0004, round(d_hi, 4)}):
        (tmp_path / f"sim{d}").mkdir()
        p, _, data = run(servo, tmp_path / f"sim{d}", realtime=False,
                         **{**keys, "plant.command_delay": d})
        assert p.returncode == 0, p.stderr
        runs.append(data)
    t = d1["ts"]
    t = t[(t > 0.1) & (t < runs[0]["ts"][-1])]

    def path(d, c=("xm", "ym", "zm")):
        return np.stack([np.interp(t, d["ts"], d[k]) for k in c], axis=1)

    sims = [path(d) for d in runs]
    x_rt = path(d1)
    spread = max(np.linalg.norm(a - b, axis=1).max() for a in sims for b in sims)
    nearest = np.min([np.linalg.norm(x_rt - x, axis=1) for x in sims], axis=0)
    assert nearest.max() <= spread, (nearest.max(), spread, d_hi)
    assert np.ptp(sims[0][:, 0]) > 20 * spread            # the comparison is not vacuous
    late = t > 0.5
    rms = [np.sqrt(np.mean(path(d, ("e_normalm",))[late] ** 2)) for d in (runs[0], d1)]
    assert rms[1] == pytest.approx(rms[0], rel=0.1)


@pytest.mark.parametrize("fault, words", [
    ({"fault.jitter_at": 0.5, "fault.jitter_by": 0.025, "safety.jitter_limit": 0.012},
     "sample-period jitter"),
    ({"fault.stall_at": 0.5}, "the robot cut its power: watchdog"),
], ids=["jitter", "stall"])
def test_injected_faults_stop_on_the_real_clock(servo, tmp_path, fault, words):
    """The simulated-time loop's faults in real time: one tick 25 ms late is seen by the
    jitter monitor on the measured period (limit 12 ms here, above the hiccups of a loaded
    machine: a limit of 1.5 ms against 2 ms late was tripped early by one); torques that
    stop coming trip the robot process's watchdog (0.05 s), and its samples say so."""
    p, s, _ = run(servo, tmp_path, calm_until=0.5, **{**LOOSE, "duration": 1.5, **fault})
    assert p.returncode == 3, (p.stderr, s)
    assert words in s["reason"], s["reason"]
    assert 0.5 <= s["t_end"] < 0.7


def test_hapgen_run_realtime_writes_the_figures(servo, tmp_path):
    """`hapgen run SCENE --realtime`: the summary's real-time section (numpy's percentiles
    of timing.csv) agrees with the executable's own (nth_element) at the maximum, which
    both take from the same samples, and realtime.png is written."""
    text = (scene.DEFAULT_SCENE.read_text()
            .replace("duration = 10.0", "duration = 1.0")
            .replace("jitter_limit = 0.0005", "jitter_limit = 0.05")
            .replace("watchdog = 0.005 ", "watchdog = 0.05 "))
    text = re.sub(r"\[accuracy\][^\[]*", "", text) + "\n[realtime]\nsample_timeout = 0.05\n"
    path = tmp_path / "rt_scene.toml"
    path.write_text(text)
    out = tmp_path / "out"
    assert scene.run(path, out=out, realtime=True) == 0
    summary = json.loads((out / "summary.json").read_text())
    rt = summary["realtime"]
    assert (out / "realtime.png").stat().st_size > 10_000
    assert "## Real time: 1000 Hz" in (out / "summary.md").read_text()
    assert "realtime.sample_timeout = 0.05" in (out / "servo.cfg").read_text()
    # every scheduled tick ran or was counted as a missed deadline (a loaded machine's)
    assert rt["allocations_after_startup"] == 0 and rt["ticks"] + rt["overruns"] >= 990
    exe = rt["executable"]
    for key in ("jitter", "latency", "cpu"):          # %.9g in both the CSV and the JSON
        assert rt[f"{key}_s"]["max"] == pytest.approx(exe[f"{key}_s_max"], rel=1e-8, abs=1e-12)
    assert rt["cpu_s"]["p50"] <= rt["cpu_s"]["p99"] <= rt["cpu_s"]["max"]
