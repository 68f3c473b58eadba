"""The policy node's model reloader: announcements on ``drgmm/model``, ``~/reload_model`` and a new
``model_path`` load a model file in a background thread, build its policy there, and swap it into the node.

Loads coalesce (only the newest pending request is loaded; every waiter gets the answer of the load that served
it); a repeated announcement (one of the last 64, or the model loaded) is ignored. An announcement's file is
placed by :func:`drgmm_core.robot.model_transfer.place_model` (the announced path when it holds the announced
checksum, else the message's bytes, checked, written into the node's cache directory), and the cache is pruned
to the loaded file. A file that cannot be read or does not fit the robot is refused and the old policy stays.

Importing this module changes nothing global.
"""

from __future__ import annotations

import os
import threading
from collections import deque
from pathlib import Path
from typing import Any, Callable

from rclpy.task import Future

from drgmm_core.errors import DrgmmInputError, error_line
from drgmm_core.model import DrGmmModel
from drgmm_core.robot.learner import UpdateResult, file_sha256
from drgmm_core.robot.model_transfer import place_model, prune_cache
from drgmm_core.robot.policy import Policy

from .conversions import learning as learning_conv

#: announcements remembered, to ignore one that comes again (both subscriptions, a repeated latched message)
SEEN = 64


class ModelReloader:
    """The reloads of ``node`` (a :class:`drgmm_ros.policy_node.PolicyNode`: the reloader reads its ``policy``,
    ``policy_path``, ``robot``, ``settings``, ``follow_updates``, ``model_path`` and swaps its ``policy`` and
    ``policy_path``); ``cache_dir`` holds the files received over ROS, ``resolve`` turns a ``model_path`` value into
    the file's path and ``status(level, message, values)`` publishes a status."""

    def __init__(self, node: Any, cache_dir: Path, resolve: Callable[[str], Path],
                 status: Callable[[str, str, dict], None]) -> None:
        self.node, self.cache_dir, self.resolve, self.status = node, cache_dir, resolve, status
        self.lock = threading.Lock()  # guards the pending job, the waiters, the announcements seen, the swap
        self._pending: tuple[str, int | None, UpdateResult | None] | None = None
        self._waiters: list[Future] = []
        self._seen: deque[tuple[str, int | None, str]] = deque(maxlen=SEEN)  # announcements already handled
        self._current_sha: tuple[tuple, str | None] = ((), None)  # (file identity, sha256) of the policy's file
        self._loader: threading.Thread | None = None

    # ------------------------------------------------------------------ the node's callbacks
    def on_model(self, msg) -> None:
        """A ``drgmm_interfaces/ModelUpdate`` announcement: loaded when ``follow_model_updates`` is true."""
        log = self.node.get_logger()
        try:
            update = learning_conv.model_update_from_msg(msg)
            version, path = update.version, str(update.path or "")
            if not self.node.follow_updates:
                log.info(f"model update v{version} ({path or 'no path'}) ignored: follow_model_updates is false")
                return
            self.request_reload(path, version, update=update)
        except DrgmmInputError as exc:
            log.warn(f"model update refused: {exc}")
            self.status("warn", f"model update refused: {exc}", {"event": "model_refused"})
        except Exception as exc:  # pragma: no cover
            log.error(f"model update failed: {error_line(exc)}")

    async def on_reload(self, request, response):
        """``~/reload_model`` (``std_srvs/Trigger``): reload ``model_path``; answers when that load is done."""
        if self.node.policy is None:
            response.success, response.message = False, "not configured"
            return response
        done = Future(executor=self.node.executor)
        done.add_done_callback(lambda _: None)  # a done callback wakes the executor when the loader sets it
        self.request_reload(self.node.model_path, None, done)
        response.success, response.message = await done
        return response

    # ------------------------------------------------------------------ loading
    def request_reload(self, path: str, version: int | None = None, done: Future | None = None,
                       update: UpdateResult | None = None) -> None:
        """Load ``path`` in the background (the latest request wins if several arrive during a load); ``update``:
        the announcement it came with (its bytes and checksum, :func:`~drgmm_core.robot.model_transfer.place_model`);
        ``done`` gets (success, message) when the load that serves this request ends."""
        sha = update.sha256 if update is not None else ""
        job = (str(self.resolve(path)) if path or not sha else "", version, update)
        with self.lock:
            if version is not None:
                key = (job[0], version, sha)
                node = self.node
                if key in self._seen or (not sha and job[:2] == (node.policy_path,
                                                                  getattr(node.policy, "model_version", None))):
                    return  # the same announcement again (both subscriptions, or a repeated latched message)
                self._seen.append(key)
            self._pending = job
            if done is not None:
                self._waiters.append(done)
            if self._loader is None or not self._loader.is_alive():
                self._loader = threading.Thread(target=self._load_loop, name="policy_model_loader", daemon=True)
                self._loader.start()

    def _load_loop(self) -> None:
        while True:
            with self.lock:
                job, self._pending = self._pending, None
                waiters, self._waiters = self._waiters, []
                if job is None:
                    return
            answer = self._load(*job)
            for w in waiters:
                w.set_result(answer)

    def _policy_sha(self) -> str | None:
        """The sha256 of the file the current model was loaded from (None: unreadable), kept while the file is
        unchanged."""
        path = self.node.policy_path
        try:
            st = os.stat(path)
            ident = (path, st.st_mtime_ns, st.st_size)
        except OSError:
            return None
        if self._current_sha[0] != ident:
            self._current_sha = (ident, file_sha256(path))
        return self._current_sha[1]

    def _load(self, path: str, version: int | None, update: UpdateResult | None = None) -> tuple[bool, str]:
        node, log = self.node, self.node.get_logger()
        old = node.policy
        if old is None:
            return False, "not configured"
        announced, source, checked = path, "path", False
        try:
            if update is not None and update.sha256:
                if version == old.model_version and update.sha256 == self._policy_sha():
                    return True, f"model v{version} (sha256 {update.sha256[:12]}...) is loaded already"
                placed = place_model(update, self.cache_dir)
                path, source, checked = str(placed.path), placed.source, placed.checked
            model = DrGmmModel.load(path)
            node.task.check_model(model, path)  # a model of another task's context is refused
            new = Policy(model, node.robot, node.settings, node.reference)
        except Exception as exc:  # a bad file or checksum, or anything else: the same answer, never a dead thread
            text = (f"model {'v' + str(version) + ' ' if version is not None else ''}from "
                    f"{path or 'the announcement'} refused, keeping model v{old.model_version} ({node.policy_path}): "
                    f"{error_line(exc)}")
            log.error(text)
            self.status("error", text, {"event": "model_refused", "path": path, "model_version": old.model_version})
            return False, text
        new.settings = node.settings
        with self.lock:
            node.policy, node.policy_path = new, path  # the swap: one assignment, seen by the next request
        try:  # before the status: a load's status finds the cache holding the loaded version's file only
            prune_cache(self.cache_dir, path)  # the received files of older versions
        except Exception as exc:  # pragma: no cover - a cache that cannot be listed: the model is loaded anyway
            log.warn(f"model cache {self.cache_dir} not pruned: {error_line(exc)}")
        if version is not None and version != new.model_version:
            log.warn(f"model {path} announced as v{version} holds v{new.model_version}")
        sha = update.sha256 if checked else ""
        how = {("path", True): f", the announced file, sha256 {sha[:12]}... checked",
               ("message", True): f", received over ROS ({update.size if update else 0} bytes, sha256 {sha[:12]}... "
                                  f"checked; announced at {announced or 'no path'})"}.get((source, checked), "")
        text = (f"model v{new.model_version} loaded from {path}{how} ({model.gmm_.n_components} components); "
                f"was v{old.model_version}")
        log.info(text)
        self.status("ok", text, {"event": "model_loaded", "model_version": new.model_version, "path": path,
                                 "source": source, "sha256": sha, "announced_path": announced})
        return True, text
