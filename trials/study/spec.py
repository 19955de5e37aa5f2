"""The study file (TOML): parsing and validation (docs/reference/study-file.md).

Every message names the file and the key, e.g.
``study.toml: conditions[2].controller: unknown controller 'risk-avers' (did you mean 'risk-averse'?)``,
and is raised before anything runs.  Keys beyond the contract are documented
in docs/reference/study-file.md.
"""

from __future__ import annotations

import difflib
import hashlib
import json
import math
import re
import tomllib
from dataclasses import dataclass, field, replace
from pathlib import Path

from assistlab import controllers
from assistlab.app.bridge.auth import load_key, require_loopback_without_key
from assistlab.app.bridge.client import parse_address
from assistlab.models.basics.errors import InputError
from assistlab.trials.analysis.hypotheses import KEYS as HYPOTHESIS_KEYS
from assistlab.trials.analysis.hypotheses import AnalysisPlan, parse_plan
from assistlab.trials.humans import (
    DISAGREEMENT,
    NOVEL_DEVIATION,
    PROFILES,
    intent_params,
    longest_duration,
    profile_params,
)
from assistlab.trials.loop import EXTRA_TIME, MAX_TIME_LIMIT
from assistlab.trials.study.flow import SessionFlow, parse_session
from assistlab.trials.study.population import member_seed, split_params, stable_member

ORDERS = ("sequential", "random", "latin-square")
#: what a scripted participant intends in evaluation (and practice): the way of acquisition run 1
#: (the profile's own), the other variant the demonstrations showed where they disagreed (run 2's
#: disagreement segments: the binary choice of the paper's Fig. 5), or a deviation the model never
#: saw (``deviation`` segments, default :data:`assistlab.trials.humans.NOVEL_DEVIATION`)
INTENTS = ("as-demonstrated", "alternative", "novel")
MAX_STATES = 200
OPERATOR = "operator"
#: most members of one population entry (``[[participants]] group = ..., n = ...``)
MAX_GROUP = 1000
#: most repetitions of each condition, and most practice trials, per participant: 100 is a day at the device
#: for a person (conditions x repetitions trials of ~11 s plus questionnaires), and its plans are made ahead
MAX_REPETITIONS = 100
MAX_PRACTICE = 100
NAME_MAX = 255            #: bytes of a file name (Linux, macOS)

#: adaptive-risk's parameters a calibrated condition sets itself (``alarm`` has no effect with a calibration)
CALIBRATED_KEYS = ("baseline", "alarm_level", "alarm")

_SECTIONS = {
    "study": {"name", "seed", "description"},
    "participants": {"id", "group", "n", "human", "params", "disagreement", "device", "device_key", "condition_params"},
    "acquisition": {"states"},
    "conditions": {"name", "controller", "theta", "params", "risk", "intent", "deviation", "calibrate"},
    "evaluation": {"repetitions", "order", "practice", "time_limit", "intent"},
    "hypotheses": HYPOTHESIS_KEYS,
    "sesoi": set(),     # metric names (checked by parse_plan)
    "pareto": set(),    # checked by parse_plan
    "session": set(),   # checked by assistlab.trials.study.flow.parse_session
}
#: an operator's id is a pseudonym: a code of letters and digits such as P01, never a name
#: (every output carries it; the list of who is who stays with the lab, outside assistlab)
PSEUDONYM = re.compile(r"^[A-Z]{1,3}[0-9]{1,4}$")


@dataclass(frozen=True)
class Participant:
    """One participant: a scripted profile (with parameter overrides) or an operator."""

    id: str
    human: str
    params: dict = field(default_factory=dict)
    #: disagreement segments for acquisition run 2 (None: the profile default)
    disagreement: tuple | None = None
    #: the population entry it was drawn from ("" for a participant written out by id)
    group: str = ""
    #: the seed of its draw (:func:`assistlab.trials.study.population.member_seed`; None without a draw)
    seed: int | None = None
    #: the names of the ``params`` that were drawn from a distribution
    drawn: tuple = ()
    #: draws of its parameters refused before its own, their loop with the object unstable
    #: (:func:`assistlab.trials.study.population.stable_member`)
    redraws: int = 0
    #: ``udp://HOST:PORT`` of the haptic device an operator's trials run on (None: the window)
    device: str | None = None
    #: the link's pre-shared key file (:func:`assistlab.app.bridge.auth.load_key`), relative paths from the
    #: study file's folder; None: unauthenticated, a device on loopback only
    device_key: str | None = None
    #: condition name -> plugin parameters of this participant's own, over the condition's (e.g. adaptive-risk's
    #: ``baseline`` and ``alarm_level`` calibrated on the participant's practice)
    condition_params: dict = field(default_factory=dict)

    @property
    def scripted(self) -> bool:
        return self.human != OPERATOR


@dataclass(frozen=True)
class Condition:
    """An evaluation condition: a controller with optional theta, risk and plugin parameters,
    and what the scripted participant intends (:data:`INTENTS`)."""

    name: str
    controller: str
    theta: float | None = None
    params: dict = field(default_factory=dict)
    risk: float | None = None
    intent: str = "as-demonstrated"
    #: the segments a "novel" intent adds to the participant's own (None: NOVEL_DEVIATION)
    deviation: tuple | None = None
    #: adaptive-risk calibrated on each scripted participant's practice before its trials of this condition
    #: (:mod:`assistlab.trials.study.calibration`)
    calibrate: bool = False

    def controller_params(self, participant: Participant | None = None) -> dict:
        """The plugin's parameters: ``params``, ``theta`` and ``risk``, and the participant's own for this
        condition (:attr:`Participant.condition_params`) over them."""
        p = dict(self.params)
        if self.theta is not None:
            p["theta"] = self.theta
        if self.risk is not None:
            p["risk"] = self.risk
        if participant is not None:
            p.update(participant.condition_params.get(self.name, {}))
        return p

    def deviation_segments(self) -> list[dict]:
        """The segments of a "novel" intent."""
        return [dict(s) for s in (self.deviation if self.deviation is not None else NOVEL_DEVIATION)]


@dataclass(frozen=True)
class Study:
    """A validated study file."""

    name: str
    seed: int
    participants: tuple[Participant, ...]
    conditions: tuple[Condition, ...]
    #: HMM states of the task model (the study file's ``acquisition.states``)
    n_states: int = 40
    repetitions: int = 1
    order: str = "sequential"
    practice: int = 0
    time_limit: float | None = None
    description: str = ""
    source: str = "study"
    sha256: str = ""
    #: a hash of the study file's content but the participants' ``condition_params`` (:func:`design_sha256`):
    #: a participant's calibration may be added to a running study (assistlab.trials.study.runner.prepare_output)
    design_sha256: str = ""
    #: the hypotheses and smallest effect sizes of interest (:mod:`assistlab.trials.analysis.hypotheses`)
    plan: AnalysisPlan = field(default_factory=AnalysisPlan)
    #: what operator participants see at the window (``[session]``)
    session: SessionFlow = field(default_factory=SessionFlow)


def _fail(src, key, message):
    raise InputError(f"{src}: {key}: {message}")


def _unknown_keys(src, where, table, allowed):
    for key in table:
        if key not in allowed:
            close = difflib.get_close_matches(key, sorted(allowed), n=1)
            hint = f" (did you mean '{close[0]}'?)" if close else ""
            _fail(src, f"{where}.{key}" if where else key, f"unknown key{hint}")


def _table(src, key, value):
    if not isinstance(value, dict):
        _fail(src, key, f"must be a table, got {type(value).__name__} {value!r}")
    return value


def _tables(src, key, value, header):
    if not isinstance(value, list) or not value:
        _fail(src, key, f"must be one or more {header} tables")
    for i, entry in enumerate(value):
        _table(src, f"{key}[{i}]", entry)
    return value


def _segments(src, key, value):
    if not isinstance(value, list) or not all(isinstance(v, dict) for v in value):
        _fail(src, key, "must be a list of segment tables, e.g. [{ kind = \"pause\", t = 2.0, duration = 0.4 }]")
    return value


def _int(src, key, value, minimum, maximum=None):
    if (isinstance(value, bool) or not isinstance(value, int) or value < minimum
            or (maximum is not None and value > maximum)):
        bound = f"from {minimum} to {maximum}" if maximum is not None else f">= {minimum}"
        _fail(src, key, f"must be an integer {bound}, got {value!r}")
    return value


def _number(src, key, value):
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        _fail(src, key, f"must be a finite number, got {value!r}")
    return float(value)


def _str(src, key, value):
    if not isinstance(value, str) or not value.strip():
        _fail(src, key, f"must be a non-empty string, got {value!r}")
    return value


def _plain_name(src, key, value, longest: int = NAME_MAX):
    """A name that becomes a folder name (and a CSV cell): no separators, no control characters, at most
    ``longest`` bytes of UTF-8 (a file name's limit on Linux and macOS is 255)."""
    value = _str(src, key, value)
    if any(ch in value for ch in "/\\ ") or value.startswith("."):
        _fail(src, key, f"must be a plain name (no spaces or slashes), got {value!r}")
    if any(ord(ch) < 32 or ord(ch) == 127 for ch in value):
        _fail(src, key, f"must be a plain name (no NUL, newline or other control character), got {value!r}")
    if len(value.encode("utf-8")) > longest:
        _fail(src, key, f"must be at most {longest} bytes (a folder name), got {len(value.encode('utf-8'))}")
    return value


def _device_key(src, where, p, base):
    """The key of ``p["device_key"]`` (checked: a private file of 32 bytes or more), or None without one."""
    if "device_key" not in p:
        return None
    if p.get("device") is None:
        _fail(src, f"{where}.device_key", "needs device = \"udp://HOST:PORT\": the key is the device link's")
    path = _str(src, f"{where}.device_key", p["device_key"])
    try:
        return load_key(Path(base or ".") / path)
    except InputError as exc:
        _fail(src, f"{where}.device_key", str(exc))


def _intent(src, key, value):
    if value not in INTENTS:
        close = difflib.get_close_matches(str(value), INTENTS, n=1)
        hint = f" (did you mean '{close[0]}'?)" if close else ""
        _fail(src, key, f"must be one of {', '.join(INTENTS)}, got {value!r}{hint}")
    return value


def _population(src, where, p, study_seed, index, earlier) -> list[Participant]:
    """The members of a population entry: ``group = "G1", n = 24, human = ..., params = {...}``.

    Member ``k`` (1-based) is participant ``G1-01`` ... ``G1-24``; its drawn parameters
    come from :func:`~assistlab.trials.study.population.member_seed` of the study
    seed, the entry's index and ``k``, so the draw is fixed by the file alone.
    """
    if "id" in p:
        _fail(src, f"{where}.id", "give id (one participant) or group and n (a population), not both")
    group = _plain_name(src, f"{where}.group", p.get("group"), NAME_MAX - 1 - len(str(MAX_GROUP)))   # "G-0001"
    n = _int(src, f"{where}.n", p.get("n", 1), 1, MAX_GROUP)
    human = _str(src, f"{where}.human", p.get("human"))
    if human == OPERATOR:
        _fail(src, f"{where}.human", "a group is drawn from distributions: operators are people, give them an id each")
    if human not in PROFILES:
        close = difflib.get_close_matches(human, list(PROFILES), n=1)
        hint = f" (did you mean '{close[0]}'?)" if close else ""
        _fail(src, f"{where}.human", f"unknown profile '{human}'{hint}")
    fixed, dists = split_params(_table(src, f"{where}.params", p.get("params", {})), f"{src}: {where}.params")
    disagreement = p.get("disagreement")
    if disagreement is not None:
        _segments(src, f"{where}.disagreement", disagreement)
        disagreement = tuple(dict(s) for s in disagreement)
    width = max(2, len(str(n)))
    members = []
    for k in range(1, n + 1):
        pid = f"{group}-{k:0{width}d}"
        if pid in {q.id for q in earlier}:
            _fail(src, f"{where}.group", f"participant id '{pid}' is taken already")
        mseed = member_seed(study_seed, index, k)
        try:
            drawn, redraws = stable_member(human, fixed, dists, mseed)
            params = dict(fixed, **drawn)
            if intent_params(human, **params).active and "person_seed" not in params:
                params["person_seed"] = mseed          # the member's own path and pace
            profile_params(human, **params)
            if disagreement is not None:
                profile_params(human, **dict(params, segments=disagreement))
        except InputError as exc:
            _fail(src, f"{where}", f"member {pid}: {exc}")
        members.append(Participant(pid, human, params, disagreement, group=group, seed=mseed, drawn=tuple(sorted(dists)),
                                   redraws=redraws))
    return members


def _with_condition_params(src, plist, participants, entries, conditions) -> list[Participant]:
    """Each participant with its entry's ``condition_params`` (``entries``: the index in ``plist`` each came
    from; a group's apply to every member), checked: a condition of the file, a table, no second ``theta``
    or ``risk``, parameters the plugin takes."""
    by_name = {c.name: c for c in conditions}
    own = []
    for i, p in enumerate(plist):
        where = f"participants[{i}].condition_params"
        table = _table(src, where, p.get("condition_params", {}))
        checked = {}
        for name, params in table.items():
            cond = by_name.get(name)
            if cond is None:
                close = difflib.get_close_matches(str(name), list(by_name), n=1)
                hint = f" (did you mean '{close[0]}'?)" if close else ""
                _fail(src, f"{where}.{name}", f"no condition named {name!r}{hint}")
            params = _table(src, f"{where}.{name}", params)
            for key in ("theta", "risk"):
                if key in params and getattr(cond, key) is not None:
                    _fail(src, f"{where}.{name}.{key}", f"{key} is given twice: the condition sets it already")
            if cond.calibrate and (set(CALIBRATED_KEYS) & set(params)):
                _fail(src, f"{where}.{name}", "the condition calibrates baseline and alarm_level itself (calibrate = true): "
                      "leave baseline, alarm_level and alarm out")
            try:
                controllers.get(cond.controller, **dict(cond.controller_params(), **params))
            except InputError as exc:
                _fail(src, f"{where}.{name}", str(exc))
            checked[name] = dict(params)
        own.append(checked)
    return [replace(q, condition_params=own[i]) if own[i] else q for q, i in zip(participants, entries)]


def _check_lengths(src, participants, origins, conditions, time_limit):
    """Refuse a scripted participant whose longest trial, without ``evaluation.time_limit``, would pass
    :data:`~assistlab.trials.loop.MAX_TIME_LIMIT` (a trial's log is preallocated): in its own way, its
    acquisition run 2's disagreement, and each "novel" condition's deviation; before anything is written."""
    if time_limit is not None:
        return
    for p in participants:
        if not p.scripted:
            continue
        own = [dict(s) for s in profile_params(p.human, **p.params).segments]
        ways = [own, [dict(s) for s in (p.disagreement if p.disagreement is not None else DISAGREEMENT)]]
        ways += [own + c.deviation_segments() for c in conditions if c.intent == "novel"]
        longest = max(longest_duration(p.human, **dict(p.params, segments=way)) for way in ways)
        if longest + EXTRA_TIME > MAX_TIME_LIMIT:
            _fail(src, origins[p.id], f"a trial of duration {longest:g} s + {EXTRA_TIME:g} s would last longer "
                  f"than {MAX_TIME_LIMIT:g} s: give a duration up to {MAX_TIME_LIMIT - EXTRA_TIME:g} s "
                  "(pauses included) or evaluation.time_limit")


def load_study(path) -> Study:
    """Read and validate a study file.

    Raises
    ------
    InputError
        One line naming the file and the key.
    """
    path = Path(path)
    src = path.name
    try:
        raw = path.read_bytes()
    except FileNotFoundError:
        raise InputError(f"{path}: no such file") from None
    except OSError as exc:
        raise InputError(f"{path}: cannot read ({exc.strerror})") from None
    try:
        doc = tomllib.loads(raw.decode("utf-8"))
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as exc:
        raise InputError(f"{src}: not valid TOML ({exc})") from None
    return parse_study(doc, src, hashlib.sha256(raw).hexdigest(), base=path.parent)


def parse_study(doc: dict, src: str = "study", sha256: str = "", base=None) -> Study:
    """Validate a parsed study document (see :func:`load_study`); ``base`` is the folder relative paths
    (``device_key``) start from (default: the working directory)."""
    _unknown_keys(src, "", doc, set(_SECTIONS))
    for section in ("study", "participants", "conditions"):
        if section not in doc:
            _fail(src, section, "missing section")
    study = _table(src, "study", doc["study"])
    _unknown_keys(src, "study", study, _SECTIONS["study"])
    name = _str(src, "study.name", study.get("name"))
    if "seed" not in study:
        _fail(src, "study.seed", "missing (every random choice flows from it)")
    seed = _int(src, "study.seed", study["seed"], 0)

    participants = []
    entries = []         # the index in [[participants]] each participant came from
    origins = {}         # participant id -> where in the file
    plist = _tables(src, "participants", doc["participants"], "[[participants]]")
    for i, p in enumerate(plist):
        where = f"participants[{i}]"
        _unknown_keys(src, where, p, _SECTIONS["participants"])
        device = p.get("device")
        if device is not None:
            if p.get("human") != OPERATOR:
                _fail(src, f"{where}.device", f"needs human = \"{OPERATOR}\": the person is at the device")
            try:
                host, _ = parse_address(device)
            except InputError as exc:
                _fail(src, f"{where}.device", str(exc))
        device_key = _device_key(src, where, p, base)
        if device is not None:
            try:
                require_loopback_without_key(host, device_key, "device", 'device_key = "FILE"')
            except InputError as exc:
                _fail(src, f"{where}.device", str(exc))
        if "group" in p:
            members = _population(src, where, p, seed, i, participants)
            origins.update((q.id, f"{where} member {q.id}") for q in members)
            participants.extend(members)
            entries.extend([i] * len(members))
            continue
        if "n" in p:
            _fail(src, f"{where}.n", "needs group = \"NAME\": n participants are drawn as members of a group")
        human = _str(src, f"{where}.human", p.get("human"))
        if human == OPERATOR and "id" not in p:
            # the next free pseudonym: P01, P02, ... in the order of the file
            taken = {q.id for q in participants} | {q.get("id") for q in plist}
            pid = next(f"P{k:02d}" for k in range(1, 10000) if f"P{k:02d}" not in taken)
        else:
            pid = _plain_name(src, f"{where}.id", p.get("id"))
        if human != OPERATOR and human not in PROFILES:
            close = difflib.get_close_matches(human, [*PROFILES, OPERATOR], n=1)
            hint = f" (did you mean '{close[0]}'?)" if close else ""
            _fail(src, f"{where}.human", f"unknown profile '{human}'{hint}")
        params = _table(src, f"{where}.params", p.get("params", {}))
        disagreement = p.get("disagreement")
        if disagreement is not None:
            _segments(src, f"{where}.disagreement", disagreement)
        if human == OPERATOR and (params or disagreement is not None):
            _fail(src, where, "an operator participant takes no params or disagreement: a person is not scripted")
        if human == OPERATOR and not PSEUDONYM.match(pid):
            _fail(src, f"{where}.id", f"an operator's id is a pseudonym such as P01 (capital letters and digits), "
                  f"got {pid!r}: it is written into every output; keep the list of who is who outside assistlab")
        if human != OPERATOR:
            try:
                profile_params(human, **params)
                if disagreement is not None:
                    profile_params(human, **dict(params, segments=disagreement))
            except InputError as exc:
                _fail(src, f"{where}", str(exc))
        if pid in {q.id for q in participants}:
            _fail(src, f"{where}.id", f"duplicate participant id '{pid}'")
        origins[pid] = where
        entries.append(i)
        participants.append(Participant(pid, human, dict(params),
                                        None if disagreement is None else tuple(dict(s) for s in disagreement),
                                        device=device, device_key=None if device_key is None else
                                        str(Path(base or ".") / p["device_key"])))

    acq = _table(src, "acquisition", doc.get("acquisition", {}))
    _unknown_keys(src, "acquisition", acq, _SECTIONS["acquisition"])
    # a 12 s execution fitted at 50 Hz has ~600 frames: more states than that cannot be fitted
    states = _int(src, "acquisition.states", acq.get("states", 40), 2, MAX_STATES)

    ev = _table(src, "evaluation", doc.get("evaluation", {}))
    default_intent = _intent(src, "evaluation.intent", ev.get("intent", "as-demonstrated"))
    conditions = []
    clist = _tables(src, "conditions", doc["conditions"], "[[conditions]]")
    for i, c in enumerate(clist):
        where = f"conditions[{i}]"
        _unknown_keys(src, where, c, _SECTIONS["conditions"])
        cname = _plain_name(src, f"{where}.name", c.get("name"))
        try:
            ctrl = controllers.canonical(_str(src, f"{where}.controller", c.get("controller")))
        except InputError as exc:
            _fail(src, f"{where}.controller", str(exc).split(";")[0])
        theta = None if "theta" not in c else _number(src, f"{where}.theta", c["theta"])
        if "theta" in c and isinstance(c.get("params"), dict) and "theta" in c["params"]:
            _fail(src, f"{where}.params.theta", "theta is given twice: keep conditions[].theta only")
        params = c.get("params", {})
        if not isinstance(params, dict):
            _fail(src, f"{where}.params", "must be a table of controller parameters")
        risk = None if "risk" not in c else _number(src, f"{where}.risk", c["risk"])
        if "risk" in c and "risk" in params:
            _fail(src, f"{where}.params.risk", "risk is given twice: keep conditions[].risk only")
        intent = _intent(src, f"{where}.intent", c["intent"]) if "intent" in c else default_intent
        deviation = c.get("deviation")
        if deviation is not None:
            if intent != "novel":
                _fail(src, f"{where}.deviation", f"applies to intent = \"novel\" only (this condition's is {intent!r})")
            _segments(src, f"{where}.deviation", deviation)
            try:
                profile_params("leader", segments=deviation)
            except InputError as exc:
                _fail(src, f"{where}.deviation", str(exc).replace("human 'leader': ", ""))
            deviation = tuple(dict(seg) for seg in deviation)
        calibrate = c.get("calibrate", False)
        if not isinstance(calibrate, bool):
            _fail(src, f"{where}.calibrate", f"must be true or false, got {calibrate!r}")
        if calibrate and ctrl != "adaptive-risk":
            _fail(src, f"{where}.calibrate", f"calibrates adaptive-risk's disagreement statistic; this condition runs {ctrl!r}")
        if calibrate and (set(CALIBRATED_KEYS) & set(params)):
            _fail(src, f"{where}.calibrate", "calibrates baseline and alarm_level itself (the practice's 0.99 quantile): "
                  "leave baseline, alarm_level and alarm out of params")
        if calibrate and any(not q.scripted for q in participants):
            _fail(src, f"{where}.calibrate", "runs scripted practice trials; an operator's calibration goes into their "
                  "condition_params (assistlab calibrate prints it)")
        cond = Condition(cname, ctrl, theta, dict(params), risk, intent, deviation, calibrate)
        try:
            plugin = controllers.get(ctrl, **cond.controller_params())
        except InputError as exc:
            _fail(src, where, str(exc))
        at_device = [q for q in participants if q.device is not None]
        if at_device and not plugin.rows_carry_law():
            # a device participant's trials run in table mode: refused here, not at that trial of the session
            _fail(src, f"{where}.controller", f"'{ctrl}' applies a force in proportion to the measured human force, "
                  f"which a device's table cannot carry, and {at_device[0].id} is at a device")
        if cname in {q.name for q in conditions}:
            _fail(src, f"{where}.name", f"duplicate condition name '{cname}'")
        conditions.append(cond)
    participants = _with_condition_params(src, plist, participants, entries, conditions)

    _unknown_keys(src, "evaluation", ev, _SECTIONS["evaluation"])
    repetitions = _int(src, "evaluation.repetitions", ev.get("repetitions", 1), 1, MAX_REPETITIONS)
    order = ev.get("order", "sequential")
    if order not in ORDERS:
        close = difflib.get_close_matches(str(order), ORDERS, n=1)
        hint = f" (did you mean '{close[0]}'?)" if close else ""
        _fail(src, "evaluation.order", f"must be one of {', '.join(ORDERS)}, got {order!r}{hint}")
    practice = _int(src, "evaluation.practice", ev.get("practice", 0), 0, MAX_PRACTICE)
    time_limit = ev.get("time_limit")
    if time_limit is not None:
        time_limit = _number(src, "evaluation.time_limit", time_limit)
        if not 0 < time_limit <= MAX_TIME_LIMIT:
            _fail(src, "evaluation.time_limit", f"must be in (0, {MAX_TIME_LIMIT:g}] s, got {time_limit}")
    _check_lengths(src, participants, origins, conditions, time_limit)
    plan = parse_plan(src, doc, conditions)
    return Study(name=name, seed=seed, participants=tuple(participants), conditions=tuple(conditions),
                 n_states=states, repetitions=repetitions, order=order, practice=practice,
                 time_limit=time_limit, description=str(study.get("description", "")), source=src,
                 sha256=sha256, design_sha256=design_sha256(doc), plan=plan,
                 session=parse_session(doc.get("session", {}), src))


def design_sha256(doc: dict) -> str:
    """A hash of a parsed study document without its participants' ``condition_params`` (comments and layout,
    which the TOML parser drops, do not count either)."""
    stripped = dict(doc, participants=[{k: v for k, v in p.items() if k != "condition_params"}
                                       for p in doc.get("participants", []) if isinstance(p, dict)])
    return hashlib.sha256(json.dumps(stripped, sort_keys=True, default=str).encode()).hexdigest()
