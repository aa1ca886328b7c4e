"""ocframe.model.model: loading and validation of model files, the handstand tree, hashing, summary."""
import math

import numpy as np
import pytest

from ocframe import OcframeError
from ocframe.model.model import load_model, model_from_dict


def base():
    return {
        "name": "chain",
        "gravity": 9.81,
        "root": {"link": "base", "position": [0.0, 0.0], "angle": 0.0},
        "links": [
            {"name": "base", "length": 0.5, "mass": 1.0, "com": 0.25, "inertia": 0.1},
            {"name": "a", "parent": "base", "joint": "ja", "length": 1.0, "mass": 2.0, "com": 0.5, "inertia": 0.2},
            {"name": "b", "parent": "a", "joint": "jb", "length": 0.8, "mass": 1.5, "com": 0.3, "inertia": 0.05},
        ],
        "points": {"tip": {"link": "b", "at": 0.8}},
    }


def _val(v):
    if isinstance(v, str):
        return '"' + v + '"'
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, list):
        return "[" + ", ".join(_val(e) for e in v) + "]"
    if isinstance(v, dict):
        return "{ " + ", ".join(f"{k} = {_val(e)}" for k, e in v.items()) + " }"
    return repr(v)


def to_toml(d):
    lines = [f"{k} = {_val(v)}" for k, v in d.items() if k not in ("root", "links", "points")]
    if "root" in d:
        lines += ["[root]"] + [f"{k} = {_val(v)}" for k, v in d["root"].items()]
    for link in d.get("links", []):
        lines += ["[[links]]"] + [f"{k} = {_val(v)}" for k, v in link.items()]
    if "points" in d:
        lines += ["[points]"] + [f"{k} = {_val(v)}" for k, v in d["points"].items()]
    return "\n".join(lines) + "\n"


def write(tmp_path, d, name="m.toml"):
    p = tmp_path / name
    p.write_text(to_toml(d))
    return p


def test_roundtrip_and_attributes(tmp_path):
    m = load_model(write(tmp_path, base()))
    assert m.name == "chain" and m.n_dof == 2 and m.joint_names == ("ja", "jb")
    assert m.link_names == ("base", "a", "b") and m.point_names == ("tip",)
    assert m.total_mass == pytest.approx(4.5) and m.gravity == 9.81
    assert m.links[1].parent == "base" and m.links[1].joint == "ja"
    assert m.root_position == (0.0, 0.0) and m.root_angle == 0.0
    assert [s.name for s in m.q] == ["q_ja", "q_jb"] and m.qdd[1].name == "qdd_jb"
    assert m.path == tmp_path / "m.toml"


def test_handstand_tree(handstand_model):
    m = handstand_model
    assert m.joint_names == ("wrist", "elbow", "shoulder", "hip_l", "knee_l", "ankle_l", "hip_u", "knee_u",
                             "ankle_u")
    assert m.n_dof == 9 and m.total_mass == pytest.approx(67.588)
    assert set(m.point_names) == {"O1", "A0", "A6", "A9"}
    q0 = np.zeros(9)
    assert m.point("O1", q0) == pytest.approx([0, 0])
    assert m.point("A0", q0) == pytest.approx([0.093, 0])
    # Straight up at q_wrist = 90 deg: the toe tip is at the summed lengths, above the wrist.
    q = np.zeros(9)
    q[0] = math.pi / 2
    assert m.point("A6", q) == pytest.approx([0, 0.201 + 0.263 + 0.568 + 0.434 + 0.372 + 0.126], abs=1e-12)
    assert m.point("distal:trunk", q) == pytest.approx([0, 1.032], abs=1e-12)
    assert m.point("proximal:thigh_u", q) == pytest.approx(m.point("distal:trunk", q))
    assert m.point("com:hand", q) == pytest.approx([0.046, 0.0])


def test_hash_stable_and_content_sensitive(tmp_path):
    m1 = load_model(write(tmp_path, base(), "a.toml"))
    m2 = model_from_dict(base())
    assert m1.hash == m2.hash  # content, not path
    d = base()
    d["links"][2]["mass"] = 1.6
    m3 = model_from_dict(d)
    assert m3.hash != m1.hash
    assert m3.family("inverse_dynamics").key != m1.family("inverse_dynamics").key


def test_summary(handstand_model):
    s = handstand_model.summary()
    assert "gymnast" in s and "67.588" in s
    assert "      shin_l (joint knee_l)" in s  # indented by depth
    assert "wrist, elbow, shoulder, hip_l" in s and "A6 on foot_l" in s
    assert "n_dof = 9" in s and "operations after cse: M " in s


def test_unknown_point_and_family_kind():
    m = model_from_dict(base())
    with pytest.raises(OcframeError, match="unknown point 'nope'.*tip"):
        m.sym_point("nope")
    with pytest.raises(OcframeError, match="unknown point 'com:zz'"):
        m.point("com:zz", [0.0, 0.0])
    with pytest.raises(OcframeError, match="unknown family kind 'torque'"):
        m.family("torque")


def mutate(fn):
    d = base()
    fn(d)
    return d


def _set(path, value):
    def f(d):
        obj = d
        for k in path[:-1]:
            obj = obj[k]
        obj[path[-1]] = value
    return f


def _del(path):
    def f(d):
        obj = d
        for k in path[:-1]:
            obj = obj[k]
        del obj[path[-1]]
    return f


CASES = {
    "duplicate link": (_set(("links", 2, "name"), "a"), r"link 'a'.*field 'name'.*two links"),
    "duplicate joint": (_set(("links", 2, "joint"), "ja"), r"link 'b'.*field 'joint'.*also the joint of link 'a'"),
    "two roots": (lambda d: (_del(("links", 2, "parent"))(d), _del(("links", 2, "joint"))(d)),
                  r"link 'b'.*field 'parent'.*is missing.*only the root"),
    "parent without joint field": (_del(("links", 2, "parent")), r"link 'b'.*field 'joint'.*without parent"),
    "root unknown": (_set(("root", "link"), "zz"), r"\[root\].*field 'link'.*'zz'.*not a link"),
    "root has parent": (_set(("root", "link"), "a"), r"link 'a'.*field 'parent'"),
    "parent unknown": (_set(("links", 2, "parent"), "zz"), r"link 'b'.*field 'parent'.*'zz'.*not a link"),
    "mass zero": (_set(("links", 1, "mass"), 0.0), r"link 'a'.*field 'mass'.*> 0, given 0.0"),
    "mass negative": (_set(("links", 1, "mass"), -2), r"link 'a'.*field 'mass'.*> 0"),
    "inertia negative": (_set(("links", 2, "inertia"), -0.1), r"link 'b'.*field 'inertia'.*>= 0"),
    "length zero": (_set(("links", 2, "length"), 0), r"link 'b'.*field 'length'.*> 0"),
    "com beyond": (_set(("links", 2, "com"), 0.9), r"link 'b'.*field 'com'.*within \[0, length=0.8\]"),
    "com negative": (_set(("links", 2, "com"), -0.1), r"link 'b'.*field 'com'"),
    "missing mass": (_del(("links", 1, "mass")), r"link 'a'.*field 'mass' is missing"),
    "missing name": (_del(("links", 1, "name")), r"link #2.*field 'name' is missing"),
    "missing joint": (_del(("links", 1, "joint")), r"link 'a'.*field 'joint' is missing"),
    "joint on root": (_set(("links", 0, "joint"), "j0"), r"link 'base'.*field 'joint'.*without parent"),
    "string number": (_set(("links", 1, "length"), "1.0"), r"link 'a'.*field 'length' must be a number, given '1.0'"),
    "bool number": (_set(("links", 1, "inertia"), True), r"link 'a'.*field 'inertia' must be a number"),
    "unknown field": (_set(("links", 1, "lenght"), 1.0), r"link 'a'.*field 'lenght' is not a known field"),
    "point unknown link": (_set(("points", "p"), {"link": "zz", "at": 0.0}), r"point 'p'.*field 'link'.*'zz'"),
    "point beyond": (_set(("points", "p"), {"link": "a", "at": 2.0}), r"point 'p'.*field 'at'.*within \[0, 1.0\]"),
    "point reserved": (_set(("points", "com"), {"link": "a", "at": 0.0}), r"point 'com'.*field 'name'.*reserved"),
    "at beyond parent": (_set(("links", 2, "at"), 1.5), r"link 'b'.*field 'at'.*within \[0, 1.0\]"),
    "no links": (_set(("links",), []), r"model.*field 'links'.*non-empty"),
    "name not string": (_set(("name",), 3), r"model.*field 'name' must be a non-empty string"),
    "gravity string": (_set(("gravity",), "g"), r"model.*field 'gravity' must be a number"),
    "root position": (_set(("root", "position"), [0.0]), r"\[root\].*field 'position'.*two finite numbers"),
}


@pytest.mark.parametrize("case", sorted(CASES))
def test_validation_errors_name_file_item_and_field(tmp_path, case):
    fn, pattern = CASES[case]
    path = write(tmp_path, mutate(fn), "bad_model.toml")
    with pytest.raises(OcframeError, match=pattern) as info:
        load_model(path)
    msg = str(info.value)
    assert "bad_model.toml" in msg and "fix:" in msg


def test_cycle_is_reported(tmp_path):
    d = base()
    d["links"].append({"name": "c", "parent": "d", "joint": "jc", "length": 1.0, "mass": 1.0, "com": 0.5,
                       "inertia": 0.1})
    d["links"].append({"name": "d", "parent": "c", "joint": "jd", "length": 1.0, "mass": 1.0, "com": 0.5,
                       "inertia": 0.1})
    with pytest.raises(OcframeError, match=r"link 'c'.*field 'parent'.*cycle \(c -> d -> c\)"):
        load_model(write(tmp_path, d))


def test_toml_syntax_error_names_file_and_line(tmp_path):
    p = tmp_path / "broken.toml"
    p.write_text('name = "x"\n[root\nlink = "a"\n')
    with pytest.raises(OcframeError, match=r"broken.toml: TOML syntax error.*line 2") as info:
        load_model(p)
    assert info.value.__cause__ is None and info.value.__suppress_context__


def test_missing_file(tmp_path):
    with pytest.raises(OcframeError, match="model file not found"):
        load_model(tmp_path / "nope.toml")


def test_attach_elsewhere_on_parent():
    d = base()
    d["links"][2]["at"] = 0.4  # b hangs from the middle of a
    m = model_from_dict(d)
    assert m.point("proximal:b", [0.0, 0.0]) == pytest.approx([0.5 + 0.4, 0.0])
