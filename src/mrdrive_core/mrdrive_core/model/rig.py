"""Rig description files: loading, validation and the frozen ``Rig``.

A rig file (YAML) describes the torsional line of the laboratory drive
system as an ordered list of elements along the shaft axis ``x`` (x = 0 at
the free end of the motor in the ``nominal`` layout):

* ``shaft``: a cylindrical macro-element of continuously distributed
  inertial-visco-elastic properties (eq. 1): length, Kirchhoff modulus G,
  density rho, J_E (polar area moment carrying elastic *and* inertial
  properties), J_I (inertia-only layer of shrink-fitted parts), Voigt
  retardation time tau and external damping c.
* ``disk``: a rigid body of mass moment of inertia I_0 at one cross-section
  (eq. 2b).
* ``coupling``: a discrete elastic coupling (massless torsional spring and
  viscous damper between two rigid hubs); the rotation angle jumps across it.

Every quantity is SI: m, Pa, kg/m^3, m^4, s, kg m^2, N m/rad, N m s/rad.
See ``docs/models.md`` for every field of the file format.

``load_rig`` validates the whole file (the line, the dampers, sensors and
segments, and the ``motor``, ``load``, ``fatigue`` and ``control`` sections
against ``model.sections``) and raises one ``RigError`` that names the file,
the field path (e.g. ``elements[3].length_m``, ``control.k_grid``) and the
reason of every error found; one bad field gives one error (positions behind
a bad element are not checked again).
"""
from __future__ import annotations

import copy
import math
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path
from typing import Any, Mapping

import yaml

from .sections import LOAD, SECTIONS, Key
from . import sensing as _sensing
from .sensing import SensingSpec, parse_sensing

RIG_PACKAGE = "mrdrive_core.rigs"
RPM_TO_RAD_S = 2.0 * math.pi / 60.0

# Default material of the shafts (quenched-and-tempered steel).
DEFAULT_SHAFT = {
    "G_pa": 80.0e9,
    "density_kg_m3": 7850.0,
    "tau_s": 0.0,
    "c_nms_rad_m": 0.0,
    "J_I_m4": 0.0,
}


class RigError(ValueError):
    """Invalid rig file.  ``errors`` lists ``(field_path, reason)`` pairs."""

    def __init__(self, errors: list[tuple[str, str]], source: str = ""):
        self.errors = list(errors)
        self.source = source
        head = f"invalid rig file {source}" if source else "invalid rig"
        lines = [f"{path}: {reason}" for path, reason in self.errors]
        super().__init__(head + ":\n  " + "\n  ".join(lines))

    def one_line(self) -> str:
        """The errors on one line: ``<file>: <field path>: <reason>; ...``."""
        text = "; ".join(f"{path}: {reason}" for path, reason in self.errors)
        return f"{self.source}: {text}" if self.source else text


# --------------------------------------------------------------------------
# frozen description
# --------------------------------------------------------------------------
@dataclass(frozen=True)
class Shaft:
    """Continuous torsional macro-element (eq. 1).

    Attributes
    ----------
    name : label.
    x_start_m, length_m : position of the left end and length [m].
    shear_modulus_pa : Kirchhoff modulus G [Pa].
    density_kg_m3 : rho [kg/m^3].
    polar_moment_m4 : J_E, elastic and inertial polar area moment [m^4].
    inertia_layer_m4 : J_I, inertia-only layer (shrink-fitted parts) [m^4].
    retardation_s : Voigt retardation time tau [s].
    external_damping : c, external (absolute) damping per unit length
        [N m s/rad per m].
    outer_radius_m : outer radius of the load-carrying cross-section [m].
    """

    name: str
    x_start_m: float
    length_m: float
    shear_modulus_pa: float
    density_kg_m3: float
    polar_moment_m4: float
    inertia_layer_m4: float
    retardation_s: float
    external_damping: float
    outer_radius_m: float
    kind: str = field(default="shaft", init=False)

    @property
    def x_end_m(self) -> float:
        """Position of the right end [m]."""
        return self.x_start_m + self.length_m

    @property
    def torsional_rigidity(self) -> float:
        """G J_E [N m^2/rad]."""
        return self.shear_modulus_pa * self.polar_moment_m4

    @property
    def inertia_per_length(self) -> float:
        """rho (J_E + J_I) [kg m^2 / m]."""
        return self.density_kg_m3 * (self.polar_moment_m4 + self.inertia_layer_m4)

    @property
    def inertia_kgm2(self) -> float:
        """Mass moment of inertia of the whole element [kg m^2]."""
        return self.inertia_per_length * self.length_m

    def wave_number_factor(self) -> float:
        """kappa / omega = sqrt(rho (J_E + J_I) / (G J_E)) [s/m]."""
        return math.sqrt(self.inertia_per_length / self.torsional_rigidity)


@dataclass(frozen=True)
class Disk:
    """Rigid body of mass moment of inertia I_0 [kg m^2] at x_m [m]."""

    name: str
    x_m: float
    inertia_kgm2: float
    kind: str = field(default="disk", init=False)

    @property
    def x_start_m(self) -> float:
        return self.x_m

    @property
    def x_end_m(self) -> float:
        return self.x_m

    @property
    def length_m(self) -> float:
        return 0.0


@dataclass(frozen=True)
class Coupling:
    """Discrete elastic coupling between two rigid hubs.

    Attributes
    ----------
    name : label.
    x_start_m, length_m : left hub position and axial installation length
        [m] (0 allowed; the spring itself is massless).
    stiffness_nm_rad : k [N m/rad].
    damping_nms_rad : d [N m s/rad].
    hub_inertia_kgm2 : (left, right) hub inertias [kg m^2].
    """

    name: str
    x_start_m: float
    length_m: float
    stiffness_nm_rad: float
    damping_nms_rad: float
    hub_inertia_kgm2: tuple[float, float]
    kind: str = field(default="coupling", init=False)

    @property
    def x_end_m(self) -> float:
        return self.x_start_m + self.length_m


@dataclass(frozen=True)
class Damper:
    """MR rotary damper with a freely rotating inertia ring (eqs. 6, 7).

    Attributes
    ----------
    name : label.
    x_m : shaft cross-section the damper housing is fixed to [m].
    ring_inertia_kgm2 : J_j of the free ring [kg m^2].
    k_min, k_max : range of the damping coefficient k_j [N m s/rad].
    lag_s : first-order lag of the MR fluid / coil [s].
    yield_torque_nm : yield torque of the viscous model scaled by k/k_max
        (0 = purely viscous) [N m].
    model : "viscous" (eq. 6, the commanded k after the lag) or "bingham"
        (the current-driven drum of the rig's ``mr_actuator`` section,
        ``model.actuator``: k_min is then its zero-field viscous coefficient
        and lag_s its current loop's small-signal time constant).
    """

    name: str
    x_m: float
    ring_inertia_kgm2: float
    k_min: float
    k_max: float
    lag_s: float
    yield_torque_nm: float
    model: str = "viscous"


@dataclass(frozen=True)
class Sensor:
    """Measured cross-section ``name`` at ``x_m`` [m]."""

    name: str
    x_m: float


@dataclass(frozen=True)
class Segment:
    """Named shaft cross-section where the elastic torque G J_E d theta/dx is
    reported.

    Attributes
    ----------
    name, description : label and what it is next to in this layout.
    x_m : position [m] (strictly inside a shaft element).
    outer_radius_m : outer radius of the shaft there [m].
    polar_moment_m4 : J_E there [m^4] (shear stress = T r / J_E).
    stress_concentration : fatigue factor K_t (shoulder, keyway, shrink fit).
    """

    name: str
    x_m: float
    outer_radius_m: float
    polar_moment_m4: float
    stress_concentration: float
    description: str


@dataclass(frozen=True)
class Nameplate:
    """Nameplate data of the rig, known to every consumer (plant and controller).

    rated_torque_nm : Mn [N m]; rated_speed_rad_s : Omega_n [rad/s];
    supply_hz : f_s [Hz]; pole_pairs : p [-].
    """

    rated_torque_nm: float
    rated_speed_rad_s: float
    supply_hz: float
    pole_pairs: int

    @property
    def sync_speed_rad_s(self) -> float:
        """Synchronous mechanical speed 2 pi f_s / p [rad/s]."""
        return 2.0 * math.pi * self.supply_hz / self.pole_pairs


@dataclass(frozen=True)
class Rig:
    """Validated rig description (all SI).

    Attributes
    ----------
    name, source, text : label, path of the file, raw YAML text (the file's
        own document first, then those of the files it extends).
    description, layout : free text; "nominal" or "reverse".
    elements : the line in order (``Shaft``, ``Disk``, ``Coupling``).
    total_inertia_kgm2 : mass moment of inertia of the line [kg m^2]
        (shafts incl. J_I layers, disks, hubs; without the free rings).
    length_m : length of the line [m].
    rated_torque_nm, rated_speed_rad_s : Mn [N m] and nominal speed [rad/s].
    supply_hz, pole_pairs : supply frequency f_s [Hz] and pole pairs p [-] of
        the motor.  These four are the rig's nameplate, the one source of
        them for the motor, the load (eq. 12's Mn/Omega_n), the estimator
        and the controllers (``nameplate()``).
    motor_segment, tool_segment : (x_start_m, x_end_m) over which the motor
        and the retarding torque are spread uniformly (exchanged in reverse).
    dampers, sensors, segments : tuples of ``Damper``, ``Sensor``,
        ``Segment``.
    motor, load, fatigue, control : the file's sections, validated against
        ``model.sections`` (known keys only, typed and in range; only the
        keys given, except ``load``, which defaults to eq. 12 with z = k = 2).
    data : the merged mapping the rig was built from (for
        ``with_parameters``).
    mr_actuator : the current-driven drums' section (``model.actuator``).
    sensing : the ``sensing`` section (``model.sensing.SensingSpec``;
        default ideal sensing).
    """

    name: str
    source: str
    text: str
    description: str
    layout: str
    elements: tuple
    total_inertia_kgm2: float
    length_m: float
    rated_torque_nm: float
    rated_speed_rad_s: float
    supply_hz: float
    pole_pairs: int
    motor_segment: tuple[float, float]
    tool_segment: tuple[float, float]
    dampers: tuple[Damper, ...]
    sensors: tuple[Sensor, ...]
    segments: tuple[Segment, ...]
    motor: dict
    load: dict
    fatigue: dict
    control: dict
    data: dict = field(repr=False, compare=False)
    mr_actuator: dict = field(default_factory=dict)
    sensing: SensingSpec = field(default_factory=SensingSpec)

    def nameplate(self) -> "Nameplate":
        """The rig's nameplate data (Mn, Omega_n, f_s, p)."""
        return Nameplate(self.rated_torque_nm, self.rated_speed_rad_s, self.supply_hz,
                         self.pole_pairs)

    def element(self, name: str):
        """The element called ``name`` (KeyError if none)."""
        for e in self.elements:
            if e.name == name:
                return e
        raise KeyError(name)

    def shafts(self) -> tuple[Shaft, ...]:
        """The shaft macro-elements in order."""
        return tuple(e for e in self.elements if e.kind == "shaft")

    def segment(self, name: str) -> Segment:
        for s in self.segments:
            if s.name == name:
                return s
        raise KeyError(name)

    def sensor(self, name: str) -> Sensor:
        for s in self.sensors:
            if s.name == name:
                return s
        raise KeyError(name)


# --------------------------------------------------------------------------
# loading
# --------------------------------------------------------------------------
def rig_names() -> list[str]:
    """Names of the rig files bundled with the package."""
    root = resources.files(RIG_PACKAGE)
    return sorted(p.name[:-5] for p in root.iterdir() if p.name.endswith(".yaml"))


def _read(name_or_path: str | Path) -> tuple[str, str, str]:
    """Return (name, source, text) of a bundled rig or a file."""
    s = str(name_or_path)
    if s in rig_names():
        res = resources.files(RIG_PACKAGE) / f"{s}.yaml"
        return s, str(res), res.read_text(encoding="utf-8")
    p = Path(s)
    if p.is_dir():
        raise RigError([("rig", "is a folder, not a rig file")], s)
    if not p.is_file():
        raise RigError([("rig", f"no bundled rig {s!r} (have {rig_names()}) "
                         "and no such file")], s)
    try:
        return p.stem, str(p.resolve()), p.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        raise RigError([("rig", f"cannot read the file: {exc}")], str(p)) from None


def _parse_yaml(text: str, source: str) -> dict:
    try:
        data = yaml.safe_load(text)
    except yaml.YAMLError as exc:
        raise RigError([("yaml", "not valid YAML: " + _yaml_reason(exc))], source) from None
    if not isinstance(data, dict):
        raise RigError([("yaml", "top level must be a mapping")], source)
    return data


def _yaml_reason(exc: yaml.YAMLError) -> str:
    """A YAML error in one line: where (line, column) and what."""
    mark = getattr(exc, "problem_mark", None)
    problem = getattr(exc, "problem", None) or str(exc).splitlines()[0]
    context = getattr(exc, "context", None)
    where = f"line {mark.line + 1}, column {mark.column + 1}: " if mark is not None else ""
    return where + (f"{problem} ({context})" if context else problem)


def load_rig(name_or_path: str | Path) -> Rig:
    """Load and validate a rig: a bundled name ("nominal", "reverse") or a
    path to a YAML file.

    A file may say ``extends: <bundled name or path>``: its top-level keys
    then replace those of the base file (shallow merge).  ``Rig.text`` holds
    the file's own text followed, as further YAML documents, by the texts
    of the files it extends.

    Raises
    ------
    RigError
        naming the field path and reason of every problem found.
    """
    name, source, text = _read(name_or_path)
    data = _parse_yaml(text, source)
    texts = [text]
    seen = {source}
    while "extends" in data:
        base_ref = data.pop("extends")
        if not isinstance(base_ref, str):
            raise RigError([("extends", "must be a rig name or a path")], source)
        if base_ref not in rig_names() and not Path(base_ref).is_absolute():
            base_ref = str(Path(source).parent / base_ref)
        try:
            _, bsrc, btext = _read(base_ref)
        except RigError as exc:
            raise RigError([("extends", reason) for _, reason in exc.errors], source) from None
        if bsrc in seen:
            raise RigError([("extends", f"cycle through {bsrc}")], source)
        seen.add(bsrc)
        base = _parse_yaml(btext, bsrc)
        texts.append(f"# extended base: {Path(bsrc).name}\n" + btext)
        merged = dict(base)
        merged.pop("extends", None)
        merged.update(data)
        if "extends" in base:
            merged["extends"] = base["extends"]
        data = merged
    full_text = "\n---\n".join(texts)
    data.setdefault("name", name)
    return rig_from_dict(data, source=source, text=full_text)


class NoRig(ValueError):
    """A recording whose metadata names no rig (not written by mrdrive's recorder)."""


def recorded_rig(meta: Mapping[str, Any], source: str = "recording") -> Rig:
    """The Rig of a recording's metadata (``io.runlog.rig_of``): the bundled
    rig of ``rig_name`` when the recorded ``rig_yaml`` is the bundled file's
    text (or none was recorded), else the merged mapping
    ``rig_merged_yaml``, else the ``rig_file`` if it exists, else the
    recorded text ``rig_yaml``.  ``source`` names the recording in errors."""
    import tempfile

    name = meta.get("rig_name", "")
    if name in rig_names():
        bundled = load_rig(name)
        if not meta.get("rig_yaml") or meta["rig_yaml"] == bundled.text:
            return bundled
    if meta.get("rig_merged_yaml"):
        return rig_from_dict(yaml.safe_load(meta["rig_merged_yaml"]),
                             source=meta.get("rig_file", source),
                             text=meta.get("rig_yaml"))
    if meta.get("rig_file") and Path(meta["rig_file"]).is_file():
        return load_rig(meta["rig_file"])
    text = meta.get("rig_yaml")
    if not text:
        raise NoRig(f"{source}: no rig in the recording's metadata")
    with tempfile.TemporaryDirectory() as d:
        f = Path(d) / f"{name or 'recorded_rig'}.yaml"
        f.write_text(text.split("\n---\n")[0])
        return load_rig(f)


def require_rig(rig, where: str):
    """``rig`` itself; TypeError for a name or a path.  The core takes loaded
    Rigs: names and paths are resolved once, at the edge (``load_rig`` in
    the CLI, a node parameter or a test fixture)."""
    if isinstance(rig, (str, bytes)) or hasattr(rig, "__fspath__"):
        raise TypeError(f"{where} takes a loaded Rig, not {rig!r} (resolve names and "
                        "paths at the edge: model.rig.load_rig)")
    return rig


def rig_from_dict(data: Mapping[str, Any], source: str = "<dict>",
                  text: str | None = None) -> Rig:
    """Validate a rig description given as a (YAML-like) mapping.

    ``text`` defaults to a YAML dump of ``data``.
    """
    data = copy.deepcopy(dict(data))
    if text is None:
        text = yaml.safe_dump(data, sort_keys=False)
    return _Builder(data, source).build(text)


def with_parameters(rig: Rig, values: Mapping[str, float]) -> Rig:
    """Copy of ``rig`` with parameters replaced.

    Parameters
    ----------
    values : ``{path: value}``; a path is like ``elements[overload].stiffness_nm_rad``
        (element by name or by index), ``elements[3].hub_inertia_kgm2[0]``,
        ``dampers[0].ring_inertia_kgm2`` or ``rated_torque_nm``.
    """
    data = copy.deepcopy(rig.data)
    for path, value in values.items():
        set_path(data, path, float(value))
    return rig_from_dict(data, source=rig.source + " (modified)")


def probe_rig(rig, couplings):
    """The rig with two angle probes per torque-meter coupling (sensors
    ``<coupling>@a`` / ``@b`` just outside its two hubs,
    ``sensing.PROBE_OFFSET_M`` [m] into the adjacent shafts) and the probe
    names per coupling (the torque meters of ``model.sensing``); ValueError
    for a name that is not a coupling of the rig."""
    data = dict(rig.data)
    sensors = list(data.get("sensors") or [])
    probes = []
    for name in couplings:
        try:
            el = rig.element(name)
        except KeyError:
            raise ValueError(f"rig {rig.name!r} has no element {name!r} for a torque "
                             "meter") from None
        if el.kind != "coupling":
            raise ValueError(f"torque meter {name!r}: element is a {el.kind}, not a "
                             "coupling")
        a, b = f"{name}@a", f"{name}@b"
        sensors += [{"name": a, "x_m": el.x_start_m - _sensing.PROBE_OFFSET_M},
                    {"name": b, "x_m": el.x_end_m + _sensing.PROBE_OFFSET_M}]
        probes.append((a, b))
    data["sensors"] = sensors
    data.pop("sensing", None)
    return rig_from_dict(data, source=rig.source + " (torque-meter probes)"), probes


def _split_path(path: str) -> list:
    parts: list = []
    for token in path.split("."):
        while token:
            if "[" in token:
                head, rest = token.split("[", 1)
                if head:
                    parts.append(head)
                key, token = rest.split("]", 1)
                parts.append(int(key) if key.lstrip("-").isdigit() else ("name", key))
            else:
                parts.append(token)
                token = ""
    return parts


def _step(node, part, path):
    if isinstance(part, tuple):
        for item in node:
            if isinstance(item, dict) and item.get("name") == part[1]:
                return item
        raise KeyError(f"{path}: no item named {part[1]!r}")
    try:
        return node[part]
    except (KeyError, IndexError, TypeError) as exc:
        raise KeyError(f"{path}: no {part!r}") from exc


def get_path(data: Mapping, path: str):
    """Value at a parameter path of a rig mapping (see ``with_parameters``)."""
    node = data
    for part in _split_path(path):
        node = _step(node, part, path)
    return node


def set_path(data: dict, path: str, value) -> None:
    """Set the value at a parameter path of a rig mapping in place."""
    parts = _split_path(path)
    node = data
    for part in parts[:-1]:
        node = _step(node, part, path)
    last = parts[-1]
    if isinstance(last, tuple):
        raise KeyError(f"{path}: path must end in a field")
    if isinstance(node, dict) and last not in node and not isinstance(last, int):
        node[last] = value
    else:
        _step(node, last, path)
        node[last] = value


# --------------------------------------------------------------------------
# validation
# --------------------------------------------------------------------------
_ELEMENT_FIELDS = {
    "shaft": {"type", "name", "length_m", "diameter_m", "bore_m", "J_E_m4",
              "J_I_m4", "G_pa", "density_kg_m3", "tau_s", "c_nms_rad_m"},
    "disk": {"type", "name", "inertia_kgm2"},
    "coupling": {"type", "name", "stiffness_nm_rad", "damping_nms_rad",
                 "hub_inertia_kgm2", "length_m"},
}
_TOP_FIELDS = {"name", "description", "layout", "rated_torque_nm",
               "rated_speed_rpm", "supply_hz", "pole_pairs", "shaft_defaults", "elements",
               "motor_segment", "tool_segment", "dampers", "sensors",
               "segments", "segment_descriptions", "motor", "load",
               "fatigue", "control", "mr_actuator", "sensing"}
#: the load section of a rig that gives none (values: ``sections.LOAD``'s defaults)
_DEFAULT_LOAD_KEYS = ("type", "z", "k")


class _Builder:
    def __init__(self, data: dict, source: str):
        self.d = data
        self.source = source
        self.errors: list[tuple[str, str]] = []

    # -- helpers ---------------------------------------------------------
    def err(self, path: str, reason: str) -> None:
        self.errors.append((path, reason))

    def num(self, m: Mapping, key: str, path: str, *, default=None,
            positive=False, nonneg=False, required=True):
        if key not in m or m[key] is None:
            if default is not None or not required:
                return default
            self.err(f"{path}.{key}" if path else key, "missing")
            return None
        p = f"{path}.{key}" if path else key
        v, why = Key(key, float, None, gt=0.0 if positive else None,
                     ge=0.0 if nonneg and not positive else None).convert(m[key])
        if why:
            self.err(p, why)
            return None
        return v

    def mapping(self, key: str, default=None) -> dict:
        v = self.d.get(key, default)
        if v is None:
            return {}
        if not isinstance(v, dict):
            self.err(key, "must be a mapping")
            return {}
        return copy.deepcopy(v)

    def unknown(self, m: Mapping, allowed: set, path: str) -> None:
        for k in m:
            if k not in allowed:
                self.err(f"{path}.{k}" if path else str(k),
                         f"unknown field (allowed: {', '.join(sorted(allowed))})")

    # -- elements ---------------------------------------------------------
    def elements(self):
        """The valid elements in order.  After an error in an element the
        positions of those behind it are unknown: ``self.broken_line`` is set
        and the location checks of dampers, sensors, segments and torque
        segments are skipped (one bad field gives one error, not a cascade);
        ``self.element_names`` holds the names of every element given."""
        n_errors = len(self.errors)
        out = self._elements()
        self.broken_line = len(self.errors) > n_errors
        return out

    def _elements(self):
        raw = self.d.get("elements")
        self.element_names = {e.get("name") for e in raw if isinstance(e, dict)} \
            if isinstance(raw, list) else set()
        if not isinstance(raw, list) or not raw:
            self.err("elements", "must be a non-empty list")
            return []
        sd = self.mapping("shaft_defaults")
        self.unknown(sd, {"G_pa", "density_kg_m3", "tau_s", "c_nms_rad_m",
                          "J_I_m4"}, "shaft_defaults")
        defaults = dict(DEFAULT_SHAFT)
        for k in DEFAULT_SHAFT:
            if k in sd:
                v = self.num(sd, k, "shaft_defaults", positive=k in
                             ("G_pa", "density_kg_m3"), nonneg=True)
                if v is not None:
                    defaults[k] = v
        out = []
        x = 0.0
        names = set()
        for i, e in enumerate(raw):
            p = f"elements[{i}]"
            if not isinstance(e, dict):
                self.err(p, "must be a mapping")
                continue
            typ = e.get("type")
            if typ not in _ELEMENT_FIELDS:
                self.err(f"{p}.type", f"unknown element type {typ!r} "
                         f"(allowed: {', '.join(sorted(_ELEMENT_FIELDS))})")
                continue
            self.unknown(e, _ELEMENT_FIELDS[typ], p)
            name = e.get("name", f"{typ}_{i}")
            if not isinstance(name, str) or not name:
                self.err(f"{p}.name", "must be a non-empty string")
                name = f"{typ}_{i}"
            if name in names:
                self.err(f"{p}.name", f"duplicate element name {name!r}")
            names.add(name)
            if typ == "shaft":
                el = self.shaft(e, p, name, x, defaults)
            elif typ == "disk":
                inertia = self.num(e, "inertia_kgm2", p, nonneg=True)
                el = None if inertia is None else Disk(name, x, inertia)
            else:
                el = self.coupling(e, p, name, x)
            if el is not None:
                out.append(el)
                x = el.x_end_m
        if out and not any(el.kind == "shaft" or el.kind == "coupling"
                           for el in out):
            self.err("elements", "need at least one shaft or coupling")
        return out

    def shaft(self, e, p, name, x, defaults):
        length = self.num(e, "length_m", p, positive=True)
        if "J_E_m4" in e:
            if "diameter_m" in e:
                self.err(f"{p}.J_E_m4", "give either J_E_m4 or diameter_m, not both")
            je = self.num(e, "J_E_m4", p, positive=True)
            radius = None if je is None else (2.0 * je / math.pi) ** 0.25
            if "bore_m" in e:
                self.err(f"{p}.bore_m", "only with diameter_m")
        else:
            d = self.num(e, "diameter_m", p, positive=True)
            bore = self.num(e, "bore_m", p, default=0.0, nonneg=True)
            je = radius = None
            if d is not None and bore is not None:
                if bore >= d:
                    self.err(f"{p}.bore_m", f"must be < diameter_m ({d:g}), got {bore:g}")
                else:
                    je = math.pi * (d ** 4 - bore ** 4) / 32.0
                    radius = d / 2.0
        vals = {}
        for key, kw in (("G_pa", {"positive": True}),
                        ("density_kg_m3", {"positive": True}),
                        ("tau_s", {"nonneg": True}),
                        ("c_nms_rad_m", {"nonneg": True}),
                        ("J_I_m4", {"nonneg": True})):
            vals[key] = self.num(e, key, p, default=defaults[key], **kw)
        if None in (length, je, radius) or None in vals.values():
            return None
        return Shaft(name, x, length, vals["G_pa"], vals["density_kg_m3"], je,
                     vals["J_I_m4"], vals["tau_s"], vals["c_nms_rad_m"], radius)

    def coupling(self, e, p, name, x):
        k = self.num(e, "stiffness_nm_rad", p, positive=True)
        d = self.num(e, "damping_nms_rad", p, default=0.0, nonneg=True)
        length = self.num(e, "length_m", p, default=0.0, nonneg=True)
        hubs = e.get("hub_inertia_kgm2", [0.0, 0.0])
        hp = f"{p}.hub_inertia_kgm2"
        if isinstance(hubs, (int, float)) and not isinstance(hubs, bool):
            hubs = [hubs, hubs]
        if not isinstance(hubs, list) or len(hubs) != 2:
            self.err(hp, "must be [left, right] inertias in kg m^2")
            return None
        hv = [self.num({f"hub_inertia_kgm2[{j}]": h}, f"hub_inertia_kgm2[{j}]",
                       p, nonneg=True) for j, h in enumerate(hubs)]
        if None in (k, d, length) or None in hv:
            return None
        return Coupling(name, x, length, k, d, (hv[0], hv[1]))

    def named_items(self, key: str, allowed: set, taken: list):
        """Yield (path, mapping) of the valid items of the list ``key``, each a
        mapping with a unique ``name`` (``taken`` holds names already used)."""
        raw = self.d.get(key, []) or []
        if not isinstance(raw, list):
            self.err(key, "must be a list")
            return
        taken = list(taken)
        for i, m in enumerate(raw):
            p = f"{key}[{i}]"
            if not isinstance(m, dict) or not isinstance(m.get("name"), str):
                self.err(p, "must be a mapping with a name")
                continue
            self.unknown(m, allowed, p)
            if m["name"] in taken:
                self.err(f"{p}.name", f"duplicate name {m['name']!r}")
                continue
            taken.append(m["name"])
            yield p, m

    # -- locations ----------------------------------------------------------
    def location(self, m: Mapping, path: str, elements, *, on_shaft=False):
        """x of a location given by ``x_m`` or ``at`` [+ ``fraction``]."""
        length = elements[-1].x_end_m if elements else 0.0
        if ("x_m" in m) == ("at" in m):
            self.err(path, "give exactly one of x_m or at")
            return None
        if "x_m" in m:
            x = self.num(m, "x_m", path)
            if x is None:
                return None
        else:
            ref = m["at"]
            try:
                el = next(e for e in elements if e.name == ref)
            except StopIteration:
                if not (self.broken_line and ref in self.element_names):
                    self.err(f"{path}.at", f"no element named {ref!r}")
                return None
            frac = self.num(m, "fraction", path, default=0.5)
            if frac is None:
                return None
            if not 0.0 <= frac <= 1.0:
                self.err(f"{path}.fraction", f"must be in [0, 1], got {frac:g}")
                return None
            x = el.x_start_m + frac * el.length_m
        if self.broken_line:
            return None  # positions unknown behind a bad element: not checked
        p = f"{path}.x_m" if "x_m" in m else f"{path}.at"
        tol = 1e-12 * max(length, 1.0)
        if x < -tol or x > length + tol:
            self.err(p, f"x = {x:g} m is outside the shaft [0, {length:g}] m")
            return None
        for e in elements:
            if e.kind != "coupling":
                continue
            if e.length_m == 0.0 and abs(x - e.x_start_m) <= tol:
                self.err(p, f"x = {x:g} m coincides with the zero-length coupling "
                         f"{e.name!r} (ambiguous side); move it onto a shaft")
                return None
            if e.x_start_m + tol < x < e.x_end_m - tol:
                self.err(p, f"x = {x:g} m lies inside coupling {e.name!r}, not on "
                         "the shaft")
                return None
        if on_shaft:
            sh = [e for e in elements if e.kind == "shaft"
                  and e.x_start_m + tol < x < e.x_end_m - tol]
            if not sh:
                self.err(p, f"x = {x:g} m is not strictly inside a shaft element")
                return None
            return x, sh[0]
        return x

    def torque_segment(self, key: str, elements):
        raw = self.d.get(key)
        if raw is None:
            self.err(key, "missing (element name, list of names or "
                     "{x_start_m, x_end_m})")
            return None
        if isinstance(raw, dict):
            self.unknown(raw, {"x_start_m", "x_end_m"}, key)
            a = self.num(raw, "x_start_m", key)
            b = self.num(raw, "x_end_m", key)
            if a is None or b is None:
                return None
            if b < a:
                self.err(f"{key}.x_end_m", "must be >= x_start_m")
                return None
            length = elements[-1].x_end_m if elements else 0.0
            if self.broken_line:
                return None  # the line's length is unknown: not checked
            if a < 0 or b > length * (1 + 1e-12):
                self.err(key, f"[{a:g}, {b:g}] m is outside the shaft [0, {length:g}] m")
                return None
            return (a, b)
        names = [raw] if isinstance(raw, str) else raw
        if not isinstance(names, list) or not all(isinstance(n, str) for n in names):
            self.err(key, "must be an element name, a list of names or "
                     "{x_start_m, x_end_m}")
            return None
        idx = []
        for n in names:
            i = next((j for j, e in enumerate(elements) if e.name == n), None)
            if i is None:
                if not (self.broken_line and n in self.element_names):
                    self.err(key, f"no element named {n!r}")
                return None
            if elements[i].kind != "shaft":
                self.err(key, f"element {n!r} is a {elements[i].kind}, torque is "
                         "distributed over shaft elements")
                return None
            idx.append(i)
        if self.broken_line:
            return None
        idx.sort()
        for a, b in zip(idx, idx[1:]):
            if any(elements[j].kind != "disk" for j in range(a + 1, b)):
                self.err(key, "elements must be contiguous (only disks between)")
                return None
        return (elements[idx[0]].x_start_m, elements[idx[-1]].x_end_m)

    # -- the rest -------------------------------------------------------------
    def build(self, text: str) -> Rig:
        d = self.d
        self.unknown(d, _TOP_FIELDS, "")
        name = d.get("name", "rig")
        if not isinstance(name, str):
            self.err("name", "must be a string")
            name = "rig"
        layout = d.get("layout", "nominal")
        if layout not in ("nominal", "reverse"):
            self.err("layout", f"must be 'nominal' or 'reverse', got {layout!r}")
            layout = "nominal"
        elements = self.elements()
        length = elements[-1].x_end_m if elements else 0.0
        rated_t = self.num(d, "rated_torque_nm", "", default=21.5, positive=True)
        rated_n = self.num(d, "rated_speed_rpm", "", default=1680.0, positive=True)
        supply = self.num(d, "supply_hz", "", default=60.0, positive=True)
        poles = self.num(d, "pole_pairs", "", default=2.0, positive=True)
        if poles is not None and poles != int(poles):
            self.err("pole_pairs", f"must be a whole number, got {poles:g}")
        if None not in (rated_n, supply, poles) and \
                rated_n * RPM_TO_RAD_S >= 2 * math.pi * supply / poles:
            self.err("rated_speed_rpm", f"{rated_n:g} rpm is not below the synchronous "
                     f"speed {60 * supply / poles:g} rpm of supply_hz/pole_pairs")
        sections = {}
        for key, section in SECTIONS.items():
            sections[key], errors = section.validate(d.get(key), key)
            for path, reason in errors:
                self.err(path, reason)
        seg_m = self.torque_segment("motor_segment", elements)
        seg_t = self.torque_segment("tool_segment", elements)
        if layout == "reverse":
            seg_m, seg_t = seg_t, seg_m

        dampers = []
        raw_d = d.get("dampers", [])
        if not isinstance(raw_d, list):
            self.err("dampers", "must be a list")
            raw_d = []
        allowed_d = {"name", "x_m", "at", "fraction", "ring_inertia_kgm2", "k_min",
                     "k_max", "lag_s", "yield_torque_nm", "model"}
        damper_names: list = []
        for i, m in enumerate(raw_d):
            p = f"dampers[{i}]"
            if not isinstance(m, dict):
                self.err(p, "must be a mapping")
                continue
            self.unknown(m, allowed_d, p)
            x = self.location(m, p, elements)
            ring = self.num(m, "ring_inertia_kgm2", p, positive=True)
            kmin = self.num(m, "k_min", p, nonneg=True)
            kmax = self.num(m, "k_max", p, positive=True)
            lag = self.num(m, "lag_s", p, default=0.0, nonneg=True)
            ty = self.num(m, "yield_torque_nm", p, default=0.0, nonneg=True)
            if kmin is not None and kmax is not None and kmax < kmin:
                self.err(f"{p}.k_max", f"must be >= k_min ({kmin:g})")
            dmodel = m.get("model", "viscous")
            if dmodel not in ("viscous", "bingham"):
                self.err(f"{p}.model", f"must be 'viscous' or 'bingham', got {dmodel!r}")
                dmodel = None
            elif dmodel == "bingham":
                if kmin is not None and kmin <= 0:
                    self.err(f"{p}.k_min", "must be > 0 for model bingham (the fluid's "
                             "zero-field viscous coefficient)")
                if lag is not None and lag <= 0:
                    self.err(f"{p}.lag_s", "must be > 0 for model bingham (the current "
                             "loop's time constant)")
                if ty:
                    self.err(f"{p}.yield_torque_nm", "must be 0 for model bingham (its "
                             "yield torque comes from mr_actuator)")
            dname = m.get("name", f"damper_{i + 1}")
            if not isinstance(dname, str) or not dname:
                self.err(f"{p}.name", "must be a non-empty string")
            elif dname in ("motor", "tool") or dname in damper_names:
                self.err(f"{p}.name", f"duplicate name {dname!r} (the dampers, 'motor' "
                         "and 'tool' name the measured cross-sections)")
            damper_names.append(dname)
            if None not in (x, ring, kmin, kmax, lag, ty, dmodel):
                dampers.append(Damper(str(dname), x, ring, kmin, kmax, lag, ty, dmodel))

        sensors = []
        if seg_m is not None and seg_t is not None:
            sensors.append(Sensor("motor", 0.5 * (seg_m[0] + seg_m[1])))
            for dm in dampers:
                sensors.append(Sensor(dm.name, dm.x_m))
            sensors.append(Sensor("tool", 0.5 * (seg_t[0] + seg_t[1])))
        for p, m in self.named_items("sensors", {"name", "x_m", "at", "fraction"},
                                     [s.name for s in sensors]):
            x = self.location(m, p, elements)
            if x is not None:
                sensors.append(Sensor(m["name"], x))

        auto = {"motor", "tool"} | {dm.name for dm in dampers}
        sensing, errors = parse_sensing(
            d.get("sensing"), [s.name for s in sensors],
            [e.name for e in elements if e.kind == "coupling"],
            [s.name for s in sensors if s.name in auto])
        for path, reason in errors:
            names_check = path.startswith(("sensing.encoders", "sensing.torque_meters"))
            if not (names_check and (self.broken_line or seg_m is None or seg_t is None)):
                self.err(path, reason)   # names unknown behind a bad element: not checked

        segments = []
        descr = d.get("segment_descriptions", {}) or {}
        if not isinstance(descr, dict):
            self.err("segment_descriptions", "must be a mapping name -> text")
            descr = {}
        raw_g = d.get("segments", []) or []
        for p, m in self.named_items("segments", {"name", "x_m", "at", "fraction",
                                                  "stress_concentration",
                                                  "description"}, []):
            loc = self.location(m, p, elements, on_shaft=True)
            kt = self.num(m, "stress_concentration", p, default=1.0)
            if kt is not None and kt < 1.0:
                self.err(f"{p}.stress_concentration", f"must be >= 1, got {kt:g}")
                kt = None
            if loc is not None and kt is not None:
                x, sh = loc
                text_d = descr.get(m["name"], m.get("description", ""))
                segments.append(Segment(m["name"], x, sh.outer_radius_m,
                                        sh.polar_moment_m4, kt, str(text_d)))
        for k in descr:
            if not (isinstance(raw_g, list) and
                    any(isinstance(m, dict) and m.get("name") == k for m in raw_g)):
                self.err(f"segment_descriptions.{k}", "no segment of that name")

        load = sections["load"] or {k: LOAD.default(k) for k in _DEFAULT_LOAD_KEYS}
        if not self.errors and any(dm.model == "bingham" for dm in dampers):
            self.check_bingham(sections["mr_actuator"] or {}, dampers)
        if self.errors:
            raise RigError(self.errors, self.source)

        total = 0.0
        for e in elements:
            if e.kind == "shaft":
                total += e.inertia_kgm2
            elif e.kind == "disk":
                total += e.inertia_kgm2
            else:
                total += sum(e.hub_inertia_kgm2)
        return Rig(name=name, source=self.source, text=text,
                   description=str(d.get("description", "")), layout=layout,
                   elements=tuple(elements), total_inertia_kgm2=total,
                   length_m=length, rated_torque_nm=rated_t,
                   rated_speed_rad_s=rated_n * RPM_TO_RAD_S,
                   supply_hz=supply, pole_pairs=int(poles),
                   motor_segment=seg_m, tool_segment=seg_t,
                   dampers=tuple(dampers), sensors=tuple(sensors),
                   segments=tuple(segments), motor=sections["motor"],
                   load=load, fatigue=sections["fatigue"],
                   control=sections["control"], data=copy.deepcopy(d),
                   mr_actuator=sections["mr_actuator"] or {}, sensing=sensing)

    def check_bingham(self, section: dict, dampers) -> None:
        """The derived coil of every bingham damper: its current loop must
        be at least as fast as the bare coil (K_a >= 0)."""
        from .actuator import MRActuator
        for i, dm in enumerate(dampers):
            if dm.model != "bingham":
                continue
            act = MRActuator.of(section, dm)
            if act.k_amp < 0:
                self.err(f"dampers[{i}].lag_s", f"must be <= the coil's L/R "
                         f"{act.coil_time_constant_s:.4g} s (a current loop cannot be "
                         "slower than its bare coil)")


# --------------------------------------------------------------------------
# the line as a chain of nodes and links (used by both structural models)
# --------------------------------------------------------------------------
@dataclass(frozen=True)
class Chain:
    """The line as nodes with lumped inertias joined by links.

    Node ``n`` sits at ``x_m[n]`` and carries the rigid-body inertia
    ``inertia_kgm2[n]`` (disks and coupling hubs there, eq. 2b).  Link ``n``
    joins node ``n`` to node ``n + 1`` and is either a ``Shaft`` (continuous
    macro-element) or a ``Coupling`` (massless spring; the angle jumps).
    Consecutive shafts meet at a node of zero inertia (conformity, eq. 2a).
    """

    x_m: tuple[float, ...]
    inertia_kgm2: tuple[float, ...]
    links: tuple


def build_chain(rig: Rig) -> Chain:
    """Condense ``rig.elements`` into a ``Chain``."""
    xs = [0.0]
    inertia = [0.0]
    links = []
    for e in rig.elements:
        if e.kind == "disk":
            inertia[-1] += e.inertia_kgm2
        elif e.kind == "shaft":
            links.append(e)
            xs.append(e.x_end_m)
            inertia.append(0.0)
        else:
            inertia[-1] += e.hub_inertia_kgm2[0]
            links.append(e)
            xs.append(e.x_end_m)
            inertia.append(e.hub_inertia_kgm2[1])
    return Chain(tuple(xs), tuple(inertia), tuple(links))
