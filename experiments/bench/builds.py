"""raylab bench: git refs and the build cache.

Each ref (a commit-ish, or `WORKTREE` for the caller's working tree with its uncommitted
changes) is checked out with `git worktree add --detach` into a cache entry of its own and built
there with a CMake preset, once; later calls reuse the build. The caller's checkout and build
folders are never touched (only the repository's worktree list learns of the new worktree).

Cache layout (`~/.cache/raylab/builds/` unless `--cache-dir` or `$RAYLAB_BENCH_CACHE` says
otherwise; `$XDG_CACHE_HOME` is honoured):

    <cache>/<commit>-<preset>/             one entry per commit and preset
    <cache>/<commit>+<diff16>-<preset>/    WORKTREE with changes: HEAD + the hash of its diff
        src/          the worktree (the preset's build folder inside it, src/build/<preset>/)
        build.log     configure and build output
        build.json    status (ok / failed and why), commit, preset, target, times, binary
    <cache>/<key>.lock                     flock while one process creates or builds the entry
    <cache>/build-times.json               recent build durations, for the ETA of cold builds

When `ccache` is on PATH it is the compiler launcher (C++ and CUDA), with CCACHE_BASEDIR at the
entry's worktree and CCACHE_NOHASHDIR set, so that the same file in another commit's worktree
is a cache hit: a new commit costs the files it changed, the link, and the configure step.
"""

from __future__ import annotations

import fcntl
import hashlib
import json
import os
import re
import shutil
import subprocess
import time
from dataclasses import dataclass, field
from typing import Callable

WORKTREE = "WORKTREE"
LOG_TAIL_LINES = 40


class BenchError(Exception):
    """Bad input: an unknown ref, no repository, a dirty tree where one is refused (exit 2)."""


# ---------------------------------------------------------------------------------------------
# git

def git(repo: str, *args: str, check: bool = True, binary: bool = False) -> str | bytes:
    p = subprocess.run(["git", "-C", repo, *args], stdout=subprocess.PIPE,
                       stderr=subprocess.PIPE, check=False)
    if check and p.returncode != 0:
        raise BenchError(f"git {' '.join(args)}: " +
                         (p.stderr.decode(errors="replace").strip() or f"exit {p.returncode}"))
    return p.stdout if binary else p.stdout.decode(errors="replace").strip()


def find_repo(path: str) -> str:
    try:
        top = git(path, "rev-parse", "--show-toplevel")
    except BenchError:
        raise BenchError(f"{path}: not inside a git repository (give the one to bench with "
                         "--repo DIR)") from None
    return str(top)


def commit_of(repo: str, ref: str) -> str:
    p = subprocess.run(["git", "-C", repo, "rev-parse", "--verify", "--quiet",
                        f"{ref}^{{commit}}"], capture_output=True, text=True, check=False)
    if p.returncode != 0 or not p.stdout.strip():
        raise BenchError(f"--ref {ref}: not a commit of {repo}")
    return p.stdout.strip()


def subject_of(repo: str, commit: str) -> str:
    return str(git(repo, "log", "-1", "--format=%s", commit, check=False))


def tracked_changes(repo: str) -> list[str]:
    """`git status --porcelain` lines of tracked files that differ from HEAD."""
    out = str(git(repo, "status", "--porcelain", "--untracked-files=no"))
    return [line for line in out.splitlines() if line.strip()]


def _untracked_files(repo: str) -> list[str]:
    out = git(repo, "ls-files", "--others", "--exclude-standard", "-z", binary=True)
    return sorted(p.decode() for p in out.split(b"\0") if p)


def worktree_diff(repo: str) -> tuple[bytes, list[str], str | None]:
    """The working tree against HEAD: (binary patch, untracked files, sha256 or None if clean).

    The hash covers the patch and every untracked (not ignored) file's name and content, so
    any change to what would be built gives another cache entry."""
    patch = git(repo, "diff", "--binary", "HEAD", binary=True)
    assert isinstance(patch, bytes)
    untracked = _untracked_files(repo)
    if not patch and not untracked:
        return patch, untracked, None
    h = hashlib.sha256(patch)
    for rel in untracked:
        h.update(b"\0untracked\0" + rel.encode() + b"\0")
        path = os.path.join(repo, rel)
        if os.path.islink(path):
            h.update(b"link\0" + os.readlink(path).encode())
        elif os.path.isfile(path):
            with open(path, "rb") as f:
                h.update(hashlib.sha256(f.read()).digest())
    return patch, untracked, h.hexdigest()


@dataclass
class Ref:
    name: str              # as given: HEAD~2, main, WORKTREE, a hash
    label: str             # file-safe and unique in this bench: the results are DIR/<label>.json
    commit: str            # full hash (HEAD's for WORKTREE)
    subject: str
    diff_sha256: str | None = None   # WORKTREE with uncommitted changes
    patch: bytes = b""
    untracked: list[str] = field(default_factory=list)

    @property
    def short(self) -> str:
        return self.commit[:12] + (f"+{self.diff_sha256[:12]}" if self.diff_sha256 else "")

    def key(self, preset: str) -> str:
        return self.commit + (f"+{self.diff_sha256[:16]}" if self.diff_sha256 else "") + \
            "-" + preset

    def header(self) -> dict:
        return {"ref": self.name, "commit": self.commit, "subject": self.subject,
                "worktree": self.name == WORKTREE, "diff_sha256": self.diff_sha256}


def file_label(name: str) -> str:
    label = re.sub(r"[^A-Za-z0-9._-]", "_", name).strip(".") or "ref"
    return label


def resolve_refs(repo: str, names: list[str]) -> list[Ref]:
    refs: list[Ref] = []
    used: set[str] = set()
    for name in names:
        if name == WORKTREE:
            commit = commit_of(repo, "HEAD")
            patch, untracked, digest = worktree_diff(repo)
            ref = Ref(name, "", commit, subject_of(repo, commit), digest, patch, untracked)
        else:
            commit = commit_of(repo, name)
            ref = Ref(name, "", commit, subject_of(repo, commit))
        label, n = file_label(name), 2
        while label in used:
            label = f"{file_label(name)}.{n}"
            n += 1
        used.add(label)
        ref.label = label
        refs.append(ref)
    return refs


# ---------------------------------------------------------------------------------------------
# The build cache

def default_cache_dir() -> str:
    if os.environ.get("RAYLAB_BENCH_CACHE"):
        return os.environ["RAYLAB_BENCH_CACHE"]
    base = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
    return os.path.join(base, "raylab", "builds")


@dataclass
class Build:
    ref: Ref
    key: str
    entry: str
    ok: bool
    binary: str = ""
    source_dir: str = ""
    cached: bool = False
    stage: str = ""          # where a failure happened: worktree, configure, build
    reason: str = ""         # one line
    log: str = ""
    log_tail: str = ""
    duration_s: float = 0.0
    ccache: bool = False

    def summary(self) -> dict:
        return {"key": self.key, "ok": self.ok, "binary": self.binary, "cached": self.cached,
                "stage": self.stage, "reason": self.reason, "log": self.log,
                "duration_s": round(self.duration_s, 1), "ccache": self.ccache}


def _tail(path: str, lines: int = LOG_TAIL_LINES) -> str:
    """The end of a build log; from the first failed step on when there is one (ninja's
    `FAILED:`, make's `Error`), so that the compiler's error is in it, not only warnings."""
    try:
        with open(path, encoding="utf-8", errors="replace") as f:
            text = f.read().splitlines()
    except OSError:
        return ""
    first = next((i for i, line in enumerate(text)
                  if line.startswith("FAILED:") or re.search(r"\*\*\* .*Error", line)), None)
    if first is not None:
        text = text[first:first + lines] + (["..."] + text[-3:]
                                            if len(text) > first + lines + 3 else
                                            text[first + lines:])
        return "\n".join(text)
    return "\n".join(text[-lines:])


def first_error(path: str) -> str:
    """The first compiler or CMake error line of a build log, shortened, or ''."""
    try:
        with open(path, encoding="utf-8", errors="replace") as f:
            for line in f:
                if re.search(r"(\berror\b|CMake Error)", line) and not line.startswith("$ "):
                    line = line.strip()
                    return line if len(line) <= 240 else line[:237] + "..."
    except OSError:
        pass
    return ""


class _Lock:
    def __init__(self, path: str):
        self.path = path

    def __enter__(self):
        os.makedirs(os.path.dirname(self.path), exist_ok=True)
        self.fd = os.open(self.path, os.O_CREAT | os.O_RDWR, 0o644)
        fcntl.flock(self.fd, fcntl.LOCK_EX)
        return self

    def __exit__(self, *exc):
        fcntl.flock(self.fd, fcntl.LOCK_UN)
        os.close(self.fd)


class BuildCache:
    def __init__(self, root: str, repo: str, preset: str, target: str = "raylab",
                 jobs: int | None = None):
        self.root = os.path.abspath(root)
        self.repo = repo
        self.preset = preset
        self.target = target
        self.jobs = jobs or os.cpu_count() or 1
        self.ccache = shutil.which("ccache")

    def entry(self, ref: Ref) -> str:
        return os.path.join(self.root, ref.key(self.preset))

    def _manifest(self, ref: Ref) -> dict | None:
        try:
            with open(os.path.join(self.entry(ref), "build.json"), encoding="utf-8") as f:
                doc = json.load(f)
            return doc if isinstance(doc, dict) else None
        except (OSError, ValueError):
            return None

    def cached(self, ref: Ref) -> Build | None:
        """The entry's build when it is complete and its binary is there, else None."""
        m = self._manifest(ref)
        if not m or m.get("status") != "ok" or m.get("target") != self.target:
            return None
        binary = m.get("binary") or ""
        if not os.access(binary, os.X_OK):
            return None
        entry = self.entry(ref)
        return Build(ref, ref.key(self.preset), entry, True, binary, os.path.join(entry, "src"),
                     cached=True, log=os.path.join(entry, "build.log"),
                     duration_s=float(m.get("duration_s") or 0), ccache=bool(m.get("ccache")))

    def typical_build_s(self) -> float | None:
        """Median of the recent build durations of this preset (for the ETA), or None."""
        times = self._times().get(self.preset) or []
        if not times:
            return None
        times = sorted(times)
        return times[len(times) // 2]

    def _times(self) -> dict:
        try:
            with open(os.path.join(self.root, "build-times.json"), encoding="utf-8") as f:
                doc = json.load(f)
            return doc if isinstance(doc, dict) else {}
        except (OSError, ValueError):
            return {}

    def _record_time(self, seconds: float) -> None:
        with _Lock(os.path.join(self.root, "build-times.lock")):
            doc = self._times()
            doc[self.preset] = ([float(t) for t in doc.get(self.preset, [])] + [seconds])[-10:]
            write_json(os.path.join(self.root, "build-times.json"), doc)

    def build(self, ref: Ref, on_line: Callable[[str], None] | None = None) -> Build:
        """Checks out and builds `ref` unless the cache has it; never raises for a failed
        build (the Build says why), only for a cache folder that cannot be written."""
        key = ref.key(self.preset)
        with _Lock(os.path.join(self.root, key + ".lock")):
            done = self.cached(ref)
            if done:
                return done
            return self._build(ref, on_line)

    def _build(self, ref: Ref, on_line: Callable[[str], None] | None) -> Build:
        entry = self.entry(ref)
        src = os.path.join(entry, "src")
        log_path = os.path.join(entry, "build.log")
        key = ref.key(self.preset)
        os.makedirs(entry, exist_ok=True)
        start = time.monotonic()
        manifest = {"status": "building", "ref": ref.name, "commit": ref.commit,
                    "diff_sha256": ref.diff_sha256, "preset": self.preset,
                    "target": self.target, "started": time.strftime("%Y-%m-%dT%H:%M:%SZ",
                                                                    time.gmtime()),
                    "ccache": bool(self.ccache), "repo": self.repo}
        write_json(os.path.join(entry, "build.json"), manifest)
        build = Build(ref, key, entry, False, source_dir=src, log=log_path,
                      ccache=bool(self.ccache))

        def fail(stage: str, reason: str) -> Build:
            error = first_error(log_path)
            build.stage, build.reason = stage, reason + (f": {error}" if error else "")
            build.log_tail = _tail(log_path)
            build.duration_s = time.monotonic() - start
            manifest.update(status="failed", stage=stage, reason=build.reason,
                            duration_s=round(build.duration_s, 1))
            write_json(os.path.join(entry, "build.json"), manifest)
            return build

        with open(log_path, "w", encoding="utf-8") as log:
            log.write(f"raylab bench: {ref.name} = {ref.short} ({ref.subject}), preset "
                      f"{self.preset}, target {self.target}\n")
            log.flush()
            try:
                self._checkout(ref, src, log)
            except (BenchError, OSError) as e:
                log.write(f"{e}\n")
                log.flush()
                return fail("worktree", f"cannot check out {ref.short}: {e}")
            env = dict(os.environ)
            # The commit the results will name: the worktree's own, or HEAD + the diff's hash.
            env["RAYLAB_GIT_COMMIT"] = ref.short
            configure = ["cmake", "--preset", self.preset, "-DBUILD_TESTING=OFF"]
            if self.ccache:
                configure += [f"-DCMAKE_CXX_COMPILER_LAUNCHER={self.ccache}",
                              f"-DCMAKE_CUDA_COMPILER_LAUNCHER={self.ccache}"]
                env["CCACHE_BASEDIR"] = src
                env["CCACHE_NOHASHDIR"] = "1"
            rc, out = _run_logged(configure, src, env, log, on_line)
            if rc != 0:
                return fail("configure", f"cmake --preset {self.preset} exited {rc}")
            m = re.findall(r"Build files have been written to: (.*)", out)
            binary_dir = m[-1].strip() if m else os.path.join(src, "build", self.preset)
            rc, _ = _run_logged(["cmake", "--build", binary_dir, "--target", self.target,
                                 "-j", str(self.jobs)], src, env, log, on_line)
            if rc != 0:
                return fail("build", f"cmake --build (target {self.target}) exited {rc}")
            binary = os.path.join(binary_dir, "raylab")
            if not os.access(binary, os.X_OK):
                return fail("build", f"the build made no {binary}")
        build.ok, build.binary = True, binary
        build.duration_s = time.monotonic() - start
        manifest.update(status="ok", binary=binary, duration_s=round(build.duration_s, 1))
        write_json(os.path.join(entry, "build.json"), manifest)
        self._record_time(build.duration_s)
        return build

    def _checkout(self, ref: Ref, src: str, log) -> None:
        if os.path.exists(src):
            # Left by an earlier attempt (or by another clone of the repository): start over.
            shutil.rmtree(src)
        git(self.repo, "worktree", "prune", check=False)
        out = git(self.repo, "worktree", "add", "--detach", src, ref.commit)
        log.write(f"git worktree add --detach {src} {ref.commit}\n{out}\n")
        if ref.diff_sha256:
            if ref.patch:
                p = subprocess.run(["git", "-C", src, "apply", "--binary", "--whitespace=nowarn",
                                    "-"], input=ref.patch, capture_output=True, check=False)
                if p.returncode != 0:
                    raise BenchError("git apply of the working tree's diff failed: " +
                                     p.stderr.decode(errors="replace").strip())
            for rel in ref.untracked:
                source, dest = os.path.join(self.repo, rel), os.path.join(src, rel)
                os.makedirs(os.path.dirname(dest), exist_ok=True)
                if os.path.islink(source):
                    os.symlink(os.readlink(source), dest)
                elif os.path.isfile(source):
                    shutil.copy2(source, dest)
            log.write(f"applied the working tree's changes (diff sha256 {ref.diff_sha256}, "
                      f"{len(ref.untracked)} untracked files)\n")
        log.flush()


def _run_logged(cmd: list[str], cwd: str, env: dict, log,
                on_line: Callable[[str], None] | None) -> tuple[int, str]:
    log.write("$ " + " ".join(cmd) + "\n")
    log.flush()
    p = subprocess.Popen(cmd, cwd=cwd, env=env, stdout=subprocess.PIPE,
                         stderr=subprocess.STDOUT, text=True, errors="replace")
    captured = []
    assert p.stdout is not None
    for line in p.stdout:
        log.write(line)
        captured.append(line)
        if on_line:
            on_line(line.rstrip("\n"))
    rc = p.wait()
    log.flush()
    return rc, "".join(captured)


def write_json(path: str, doc) -> None:
    tmp = path + ".tmp"
    with open(tmp, "w", encoding="utf-8") as f:
        json.dump(doc, f, indent=1)
        f.write("\n")
    os.replace(tmp, path)
