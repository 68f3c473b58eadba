"""The task file (drgmm_core/tasks/task_file.py): the shipped feeding file gives the feeding context exactly as the
fixed function did, every quantity measures what it says, every schema mistake is one line naming its key path."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from drgmm_core.errors import DrgmmInputError
from drgmm_core.tasks import task_file as TF
from drgmm_core.tasks.feeding import CONTEXT_NAMES, FOOD_CODES, random_scene
from drgmm_core.tasks.feeding import tags as FT

ONE_TAG = """
task: one_tag
tags:
  box: {size: 0.05}
context:
  - {name: box_x, tag: box, quantity: x}
  - {name: box_y, tag: box, quantity: y}
  - {name: box_z, tag: box, quantity: z}
  - {name: box_yaw, tag: box, quantity: yaw}
"""


def pose(R: np.ndarray | None = None, t=(0.0, 0.0, 0.0)) -> np.ndarray:
    T = np.eye(4)
    if R is not None:
        T[:3, :3] = R
    T[:3, 3] = t
    return T


def reference_context(poses: dict, food: str, head_offset) -> np.ndarray:
    """The feeding context as drgmm_core.tasks.feeding.tags.context_from_detections computed it before the task
    file (kept here verbatim as the reference the file must reproduce)."""
    code = float(FOOD_CODES[food])
    head = poses["head"]
    mouth = head[:3, 3] + head[:3, :3] @ np.asarray(head_offset, float)
    soup, apple = poses["soup_plate"][:3, 3], poses["apple_plate"][:3, 3]
    return np.array([soup[0], soup[1], apple[0], apple[1], mouth[0], mouth[1], code])


def random_feeding_poses(rng: np.random.Generator) -> dict[str, np.ndarray]:
    """Tag poses of a random feeding scene (plates flat with random yaws, the head tag facing the robot), each
    disturbed by a random small rotation as a detector's estimate would be."""
    scene = random_scene(rng)
    tags = FT.feeding_tags(scene, yaws=tuple(rng.uniform(-np.pi, np.pi, 2)))
    out = {}
    for t in tags:
        noise = Rotation.from_rotvec(rng.normal(0, 0.05, 3)).as_matrix()
        out[t.payload] = pose(t.R @ noise, t.centre + rng.normal(0, 0.003, 3))
    return out


# ------------------------------------------------------------------------------------------------ feeding
def test_the_feeding_file_declares_the_feeding_scene():
    task = TF.load_task("feeding")
    assert task.name == "feeding" and task.context_names == CONTEXT_NAMES
    assert task.payloads == FT.TAGS and task.tag_sizes(0.5) == {p: FT.SIM_TAG_SIZE for p in FT.TAGS}
    assert dict(task.choices["food"].codes) == {k: float(v) for k, v in FOOD_CODES.items()}
    assert task.choices["food"].default == "soup" and task.choices["food"].topic == "drgmm/food"
    heads = [e for e in task.entries if e.tag == FT.TAG_OF["head"]]
    assert [e.offset for e in heads] == [FT.HEAD_OFFSET] * 2
    assert task.model == "feeding" and task.robot.tool_frame == "spoon" and task.reward is not None


def test_the_feeding_file_gives_todays_contexts_bitwise_on_random_scenes():
    task = TF.load_task("feeding")
    rng = np.random.default_rng(20)
    for k in range(300):
        poses = random_feeding_poses(rng)
        food = ("soup", "apple")[k % 2]
        expected = reference_context(poses, food, FT.HEAD_OFFSET)
        names, values = task.context(poses, {"food": food})
        assert names == CONTEXT_NAMES
        assert values.tobytes() == expected.tobytes(), (k, values - expected)
        # the feeding module's function is the file's, with the head offset it is given
        assert FT.context_from_detections(_dets(poses), food).tobytes() == expected.tobytes()
        offset = rng.normal(0, 0.1, 3)
        assert (FT.context_from_detections(_dets(poses), FOOD_CODES[food], offset).tobytes()
                == reference_context(poses, food, offset).tobytes())


def _dets(poses: dict) -> dict:
    from drgmm_core.robot.vision import Detection

    return {p: Detection(p, np.zeros((4, 2)), np.eye(4), T, 0.0, True) for p, T in poses.items()}


def test_feeding_contexts_from_rendered_frames_match_the_reference():
    from drgmm_core.robot.vision import TagDetector

    task = TF.load_task("feeding")
    camera = FT.feeding_camera()
    rng = np.random.default_rng(3)
    seen = 0
    for _ in range(4):
        scene = random_scene(rng)
        dets = TagDetector(task.payloads, task.tag_sizes(0.1)).detect(FT.render_feeding_scene(camera, scene, rng),
                                                                         camera)
        poses = {p: d.T_table_tag for p, d in dets.items()}
        if task.missing_tags(poses):
            continue
        seen += 1
        assert (task.context_values(poses, {"food": "apple"}).tobytes()
                == reference_context(poses, "apple", FT.HEAD_OFFSET).tobytes())
        assert np.allclose(task.context_values(poses, {"food": "apple"}), scene.context("apple"), atol=0.01)
    assert seen >= 3


def test_missing_tags_are_named_in_the_tasks_order():
    task = TF.load_task("feeding")
    poses = random_feeding_poses(np.random.default_rng(0))
    del poses["head"], poses["soup_plate"]
    assert task.missing_tags(poses) == ["soup_plate", "head"]
    with pytest.raises(TF.MissingTags, match="soup_plate, head not seen") as info:
        task.context(poses, {"food": "soup"})
    assert info.value.missing == ("soup_plate", "head")
    poses = random_feeding_poses(np.random.default_rng(0))
    poses["spoon"] = np.eye(4)  # a tag the task does not know changes nothing
    assert task.missing_tags(poses) == []


def test_the_choice_takes_its_default_a_name_or_a_code_and_refuses_others():
    task = TF.load_task("feeding")
    poses = random_feeding_poses(np.random.default_rng(1))
    assert task.context_values(poses)[-1] == 1.0
    assert task.context_values(poses, {"food": "apple"})[-1] == 2.0
    assert task.context_values(poses, {"food": 2})[-1] == 2.0
    with pytest.raises(DrgmmInputError, match="food: 'banana' is not one of soup, apple"):
        task.context_values(poses, {"food": "banana"})
    with pytest.raises(DrgmmInputError, match="food: 3 is not one of"):
        task.context_values(poses, {"food": 3})
    with pytest.raises(DrgmmInputError, match="no choice 'drink'"):
        task.context_values(poses, {"drink": "water"})


# ------------------------------------------------------------------------------------------------ quantities
def test_each_quantity_measures_what_it_says():
    task = TF.task_from_yaml("""
task: quantities
tags:
  a: {size: 0.05}
  b:
context:
  - {name: ax, tag: a, quantity: x}
  - {name: ay, tag: a, quantity: y}
  - {name: az, tag: a, quantity: z}
  - {name: ayaw, tag: a, quantity: yaw}
  - {name: apitch, tag: a, quantity: pitch}
  - {name: aroll, tag: a, quantity: roll}
  - {name: tip_z, tag: a, quantity: z, offset: [0.0, 0.0, 0.2]}
  - {name: angle, tag: a, quantity: angle_about, about: [1.0, 1.0]}
  - {name: dist, tag: a, quantity: distance, to: b}
  - {name: tip_dist, tag: a, quantity: distance, to: b, offset: [0.1, 0.0, 0.0]}
  - {name: a_in_b_x, tag: a, quantity: x, frame: b}
  - {name: a_in_b_y, tag: a, quantity: y, frame: b}
  - {name: a_in_b_yaw, tag: a, quantity: yaw, frame: b}
  - {name: a_about_b, tag: a, quantity: angle_about, about: [0.0, 0.0], frame: b}
""")
    assert task.tag_sizes(0.1) == {"a": 0.05, "b": 0.1}
    rng = np.random.default_rng(7)
    for _ in range(50):
        yaw, pitch, roll = rng.uniform(-3.0, 3.0), rng.uniform(-1.4, 1.4), rng.uniform(-3.0, 3.0)
        Ra = Rotation.from_euler("ZYX", [yaw, pitch, roll]).as_matrix()
        ta = rng.uniform(-1, 1, 3)
        byaw = rng.uniform(-3.0, 3.0)
        Rb = Rotation.from_euler("z", byaw).as_matrix()
        tb = rng.uniform(-1, 1, 3)
        Ta, Tb = pose(Ra, ta), pose(Rb, tb)
        v = dict(zip(task.context_names, task.context_values({"a": Ta, "b": Tb})))
        assert (v["ax"], v["ay"], v["az"]) == tuple(ta)
        assert np.allclose([v["ayaw"], v["apitch"], v["aroll"]], [yaw, pitch, roll], atol=1e-9)
        assert v["tip_z"] == pytest.approx(ta[2] + 0.2 * Ra[2, 2], abs=1e-12)
        assert v["angle"] == pytest.approx(math.atan2(ta[1] - 1.0, ta[0] - 1.0), abs=1e-12)
        assert v["dist"] == pytest.approx(np.linalg.norm(ta - tb), abs=1e-12)
        assert v["tip_dist"] == pytest.approx(np.linalg.norm(ta + 0.1 * Ra[:, 0] - tb), abs=1e-12)
        local = Rb.T @ (ta - tb)
        assert (v["a_in_b_x"], v["a_in_b_y"]) == pytest.approx((local[0], local[1]), abs=1e-12)
        assert v["a_about_b"] == pytest.approx(math.atan2(local[1], local[0]), abs=1e-12)
        rel_yaw = Rotation.from_matrix(Rb.T @ Ra).as_euler("ZYX")[0]
        assert v["a_in_b_yaw"] == pytest.approx(rel_yaw, abs=1e-9)
        if abs(pitch) < 1e-3 and abs(roll) < 1e-3:  # pragma: no cover - not drawn
            assert v["a_in_b_yaw"] == pytest.approx(yaw - byaw)


def test_the_peg_file_measures_the_holes_angle_and_approach_on_the_board():
    task = TF.load_task("peg")
    assert task.context_names == ("s1", "s2") and task.model == "peg_robot"
    rng = np.random.default_rng(5)
    for _ in range(30):
        s1, s2 = rng.uniform(0.1, np.pi - 0.1), rng.uniform(-np.pi + 0.1, np.pi - 0.1)
        board = pose(Rotation.from_euler("z", rng.uniform(-np.pi, np.pi)).as_matrix(), rng.uniform(-1, 1, 3))
        radius = rng.uniform(0.1, 0.3)
        hole_local = pose(Rotation.from_euler("z", s2).as_matrix(), (radius * np.cos(s1), radius * np.sin(s1), 0.0))
        values = task.context_values({"board": board, "hole": board @ hole_local})
        assert values == pytest.approx([s1, s2], abs=1e-9)


def test_a_one_tag_file_and_shipped_names():
    task = TF.task_from_yaml(ONE_TAG)
    R = Rotation.from_euler("z", 0.3).as_matrix()
    assert task.context_values({"box": pose(R, (0.5, -0.1, 0.02))}) == pytest.approx([0.5, -0.1, 0.02, 0.3])
    assert task.source == "<string>" and not task.choices and task.robot == TF.Robot()
    shipped = TF.shipped_tasks()
    assert {"feeding", "peg"} <= set(shipped)
    assert TF.load_task(shipped["feeding"]) == TF.load_task("feeding")  # a path or the name: the same task
    assert TF.load_task(str(shipped["peg"])).entries == TF.load_task("peg").entries


def test_a_task_file_on_disk(tmp_path):
    p = tmp_path / "mine.task.yaml"
    p.write_text(ONE_TAG)
    assert TF.load_task(str(p)).context_names == ("box_x", "box_y", "box_z", "box_yaw")
    assert TF.load_task(str(p)).source == str(p)
    with pytest.raises(TF.TaskFileError, match=r"task 'nosuch': no such file and no shipped task of that name "
                                               r"\(shipped: .*feeding"):
        TF.load_task("nosuch")
    with pytest.raises(TF.TaskFileError, match="no such file"):
        TF.load_task(str(tmp_path / "absent.yaml"))
    with pytest.raises(TF.TaskFileError, match="task: empty"):
        TF.load_task(" ")


# ------------------------------------------------------------------------------------------------ validation
#: (a change to ONE_TAG's text: old -> new, the one-line error expected after "<string>: ")
MISTAKES = [
    ("quantity: yaw}", "quantity: yawn}",
     "context[3].quantity: 'yawn' is not one of x, y, z, yaw, roll, pitch, angle_about, distance"),
    ("task: one_tag", "task: 1tag", "task: '1tag' is not a name"),
    ("task: one_tag", "name: one_tag", "name: unknown key (known: task, description, tags, choices"),
    ("task: one_tag", "", "missing key 'task'"),
    ("{size: 0.05}", "{size: -0.05}", "tags.box.size: -0.05 m is outside (0, 1]"),
    ("{size: 0.05}", "{size: five}", "tags.box.size: must be a finite number, got str 'five'"),
    ("{size: 0.05}", "{size: 0.05, colour: red}", "tags.box.colour: unknown key (known: size, tf, pose_topic)"),
    ("{size: 0.05}", "{size: 0.05, tf: box_link}",
     "tags.box: one of size (a QR code), tf or pose_topic, not size and tf"),
    ("{size: 0.05}", "{tf: 'box link'}", "tags.box.tf: 'box link' is not a TF frame name"),
    ("{size: 0.05}", "{pose_topic: 'box pose'}", "tags.box.pose_topic: 'box pose' is not a ROS topic name"),
    ("{name: box_y, tag: box, quantity: y}", "{name: box_x, tag: box, quantity: y}",
     "context[1].name: 'box_x' is given twice"),
    ("{name: box_y, tag: box, quantity: y}", "{name: box_y, tag: crate, quantity: y}",
     "context[1].tag: 'crate' is not one of the tags (box)"),
    ("{name: box_y, tag: box, quantity: y}", "{name: box_y, tag: box}", "context[1]: missing key 'quantity'"),
    ("{name: box_y, tag: box, quantity: y}", "{name: box_y, quantity: y}",
     "context[1]: needs exactly one source: 'tag' (with a quantity) or 'choice'"),
    ("{name: box_y, tag: box, quantity: y}", "{name: box_y, tag: box, quantity: y, offset: [1, 2]}",
     "context[1].offset: must be a list of 3 numbers, got a list of 2"),
    ("{name: box_y, tag: box, quantity: y}", "{name: box_y, tag: box, quantity: y, offset: [1, 2, x]}",
     "context[1].offset[2]: must be a finite number, got str 'x'"),
    ("{name: box_y, tag: box, quantity: y}", "{name: box_y, tag: box, quantity: angle_about}",
     "context[1]: missing key 'about' (the point [x, y] the angle turns about) for angle_about"),
    ("{name: box_y, tag: box, quantity: y}", "{name: box_y, tag: box, quantity: y, about: [0, 0]}",
     "context[1].about: only for angle_about, not y"),
    ("{name: box_y, tag: box, quantity: y}", "{name: box_y, tag: box, quantity: distance}",
     "context[1]: missing key 'to' (the other tag) for distance"),
    ("{name: box_y, tag: box, quantity: y}", "{name: box_y, tag: box, quantity: distance, to: box}",
     "context[1].to: 'box' is the entry's own tag"),
    ("{name: box_y, tag: box, quantity: y}", "{name: box_y, tag: box, quantity: y, frame: box}",
     "context[1].frame: 'box' is the entry's own tag"),
    ("{name: box_y, tag: box, quantity: y}", "{name: box_y, tag: box, quantity: y, frame: table}",
     "context[1].frame: 'table' is neither 'base' nor one of the tags (box)"),
    ("{name: box_yaw, tag: box, quantity: yaw}", "{name: box_yaw, tag: box, quantity: yaw, offset: [0, 0, 1]}",
     "context[3].offset: an offset moves a point; yaw is the tag's orientation"),
    ("{name: box_yaw, tag: box, quantity: yaw}", "{name: box_yaw, choice: food}",
     "context[3].choice: 'food' is not one of the choices (none declared)"),
    ("{name: box_yaw, tag: box, quantity: yaw}", "{tag: box, quantity: yaw}", "context[3]: missing key 'name'"),
    ("{name: box_yaw, tag: box, quantity: yaw}", "{name: box yaw, tag: box, quantity: yaw}",
     "context[3].name: 'box yaw' is not a name"),
    ("  - {name: box_yaw, tag: box, quantity: yaw}", "  - box_yaw", "context[3]: must be a mapping, got str 'box_yaw'"),
    ("task: one_tag", "task: one_tag\nreward: feeding.reward", "reward: 'feeding.reward' is not module:function"),
    ("task: one_tag", "task: one_tag\nreward: a.b:c.d:e", "reward: 'a.b:c.d:e' is not module:function"),
    ("task: one_tag", "task: one_tag\nrobot: {tool: spoon}", "robot.tool: unknown key (known: params, urdf, "
     "tip_frame, tool_frame)"),
    ("task: one_tag", "task: one_tag\nmodel: 3", "model: must be a non-empty string, got int 3"),
    ("task: one_tag", "task: one_tag\nchoices: {food: {codes: {soup: 1, apple: 1}}}",
     "choices.food.codes: two values have the same code"),
    ("task: one_tag", "task: one_tag\nchoices: {food: {codes: {soup: 1}, default: apple}}",
     "choices.food.default: 'apple' is not one of soup"),
    ("task: one_tag", "task: one_tag\nchoices: {food: {codes: {soup: 1}, topic: 'drgmm food'}}",
     "choices.food.topic: 'drgmm food' is not a ROS topic name"),
    ("task: one_tag", "task: one_tag\nchoices: {food: {codes: []}}",
     "choices.food.codes: must be a non-empty mapping of value -> number, got a list of 0"),
]


@pytest.mark.parametrize("old, new, expect", MISTAKES, ids=[m[2][:40] for m in MISTAKES])
def test_each_mistake_is_one_line_naming_its_key(old, new, expect):
    assert old in ONE_TAG
    with pytest.raises(TF.TaskFileError) as info:
        TF.task_from_yaml(ONE_TAG.replace(old, new, 1))
    text = str(info.value)
    assert "\n" not in text and text.startswith("<string>: ") and expect in text, text
    assert isinstance(info.value, DrgmmInputError)


def test_yaml_errors_and_wrong_shapes_are_one_line():
    for text, expect in [("task: [one\n", "<string>: not YAML (line 2, column 1)"),
                         ("task: a\ntask: b\n", "<string>: not YAML (line 2, column 1)"),
                         ("- 1\n- 2\n", "<string>: must be a mapping, got a list of 2"),
                         ("", "<string>: must be a mapping, got nothing"),
                         ("task: a\ncontext: []\n", "<string>: context: must be a non-empty list of entries")]:
        with pytest.raises(TF.TaskFileError) as info:
            TF.task_from_yaml(text)
        assert "\n" not in str(info.value) and str(info.value).startswith(expect), str(info.value)


def test_the_shipped_files_are_valid_and_name_their_tags_once():
    for name, path in TF.shipped_tasks().items():
        task = TF.load_task(name)
        assert task.name == name and task.source == str(path)
        assert all(t in task.payloads for e in task.entries for t in e.tags)
        # a shipped file's tags are QR codes and give their printed sizes
        assert all(t.kind == "qr" and t.size is not None for t in task.tags.values())


def test_tags_from_tf_frames_and_pose_topics_give_the_same_entries():
    qr = TF.task_from_yaml(ONE_TAG)
    other = TF.task_from_yaml(ONE_TAG.replace("box: {size: 0.05}", "box: {tf: box_link}\n  lid: {pose_topic: lid/pose}")
                              + "  - {name: lid_z, tag: lid, quantity: z, frame: box}\n")
    assert [t.kind for t in other.tags.values()] == ["tf", "pose_topic"]
    assert other.tags["box"].tf == "box_link" and other.tags["lid"].pose_topic == "lid/pose"
    assert other.of_kind("tf") == ("box",) and other.of_kind("qr") == () and other.tag_sizes(0.1) == {}
    assert qr.of_kind("qr") == ("box",) and qr.tags["box"] == TF.Tag("box", 0.05)
    box, lid = pose(Rotation.from_euler("z", 0.4).as_matrix(), (0.5, 0.1, 0.2)), pose(t=(0.5, 0.1, 0.35))
    assert other.context_values({"box": box, "lid": lid})[:4].tobytes() == qr.context_values({"box": box}).tobytes()
    assert other.context_values({"box": box, "lid": lid})[4] == pytest.approx(0.15)
    assert other.missing_tags({"box": box}) == ["lid"]


def test_the_documented_example_is_a_valid_task_file():
    """docs/tasks.md's example parses, and the documentation names every quantity and tag kind the schema has."""
    from pathlib import Path

    doc = (Path(__file__).resolve().parents[2] / "docs" / "tasks.md").read_text()
    example = doc.split("```yaml\n", 1)[1].split("```", 1)[0]
    task = TF.task_from_yaml(example, "docs/tasks.md")
    assert task.name == "reach_box" and len(task.entries) == 8 and task.reward == "my_package.rewards:reach"
    assert task.choices["speed"].topic == "drgmm/speed" and task.robot.tool_frame == "gripper"
    assert all(f"`{q}`" in doc for q in TF.QUANTITIES) and all(f"`{k}`" in doc for k in ("size", "tf", "pose_topic"))


# ------------------------------------------------------------------------------------------------ scene and teach
REACH = """
task: reach_box
tags:
  box: {size: 0.06}
  lid: {size: 0.04}
scene:
  box: {x: [0.45, 0.60], y: [-0.12, 0.12], z: [0.02, 0.12], yaw: {choices: [0.0, 0.5]}}
  lid: {frame: box, x: 0.03, z: [0.05, 0.10]}
context:
  - {name: box_x, tag: box, quantity: x}
  - {name: box_y, tag: box, quantity: y}
  - {name: box_z, tag: box, quantity: z, offset: [0.01, 0.02, 0.0]}
  - {name: box_yaw, tag: box, quantity: yaw}
  - {name: lid_h, tag: lid, quantity: z, frame: box}
teach:
  target: {tag: lid, offset: [0.0, 0.0, 0.10]}
  approach: [0.0, 0.0, 0.05]
  duration: [4, 6]
  noise: 0.002
reward: drgmm_core.sim.scoring:reach_reward
"""


def test_the_scene_and_teach_sections_are_read():
    task = TF.task_from_yaml(REACH)
    box, lid = task.scene
    assert (box.tag, box.frame, lid.tag, lid.frame) == ("box", TF.TABLE, "lid", "box")
    assert box.coords["x"] == TF.Coordinate(None, 0.45, 0.60) and box.coords["yaw"].choices == (0.0, 0.5)
    assert box.coords["roll"] == TF.Coordinate(0.0) and not box.coords["roll"].sampled
    assert lid.coords["x"].fixed == 0.03 and lid.coords["z"].sampled
    assert task.teach == TF.Teach("lid", (0.0, 0.0, 0.1), (0.0, 0.0, 0.05), (4.0, 6.0), 0.002)
    assert TF.task_from_yaml(REACH.replace("duration: [4, 6]", "duration: 5")).teach.duration == (5.0, 5.0)
    bare = TF.task_from_yaml(ONE_TAG)
    assert bare.scene == () and bare.teach is None  # the shipped tasks bring their own code
    assert all(TF.load_task(n).scene == () for n in TF.shipped_tasks())


def test_a_coordinate_draws_in_its_range_or_among_its_choices():
    rng = np.random.default_rng(0)
    r, c = TF.Coordinate(None, -0.1, 0.2), TF.Coordinate(None, choices=(1.0, 2.0, 3.0))
    x = [r.draw(rng) for _ in range(400)]
    assert min(x) >= -0.1 and max(x) <= 0.2 and max(x) - min(x) > 0.25
    assert set(c.draw(rng) for _ in range(100)) == {1.0, 2.0, 3.0}
    state = rng.bit_generator.state
    assert TF.Coordinate(0.7).draw(rng) == 0.7 and rng.bit_generator.state == state  # a fixed value draws nothing


#: (a change to REACH's text: old -> new, the one-line error expected after "<string>: ")
SCENE_MISTAKES = [
    ("z: [0.02, 0.12]", "z: [0.12, 0.02]", "scene.box.z: a range [low, high] needs low < high, got [0.12, 0.02]"),
    ("z: [0.02, 0.12]", "z: [0.02]", "scene.box.z: a range is [low, high], got a list of 1"),
    ("z: [0.02, 0.12]", "z: high", "scene.box.z: must be a finite number, got str 'high'"),
    ("z: [0.02, 0.12]", "z: 3.5", "scene.box.z: more than 2 m from its frame"),
    ("yaw: {choices: [0.0, 0.5]}", "yaw: {choices: []}", "scene.box.yaw.choices: must be a non-empty list of numbers"),
    ("yaw: {choices: [0.0, 0.5]}", "yaw: {pick: [0.0]}", "scene.box.yaw.pick: unknown key (known: choices)"),
    ("yaw: {choices: [0.0, 0.5]}", "yaw: 0, pitch: 1.6", "scene.box.pitch: must stay inside (-pi/2, pi/2)"),
    ("yaw: {choices: [0.0, 0.5]}", "yaw: {choices: [0.0, 3.3]}",
     "scene.box.yaw: a drawn angle must stay inside (-pi, pi] (the measured context wraps there"),
    ("yaw: {choices: [0.0, 0.5]}", "yaw: [2.8, 3.3]", "scene.box.yaw: a drawn angle must stay inside (-pi, pi]"),
    ("yaw: {choices: [0.0, 0.5]}", "yaw: 0, roll: [-3.2, 0.0]",
     "scene.box.roll: a drawn angle must stay inside (-pi, pi]"),
    ("yaw: {choices: [0.0, 0.5]}", "yaw: 0, colour: red",
     "scene.box.colour: unknown key (known: x, y, z, yaw, pitch, roll, frame)"),
    ("  lid: {frame: box,", "  cup: {frame: box,", "scene.cup: 'cup' is not one of the tags (box, lid)"),
    ("  lid: {frame: box,", "  lid: {frame: cup,", "scene.lid.frame: 'cup' is neither 'table' nor a tag placed "
     "before it (box)"),
    ("  lid: {frame: box, x: 0.03, z: [0.05, 0.10]}\n", "",
     "scene: tag 'lid' (context entry 'lid_h') is not placed"),
    ("  - {name: box_yaw, tag: box, quantity: yaw}\n", "",
     "scene.box.yaw: drawn, but no context entry measures it ({tag: box, quantity: yaw, frame: base})"),
    ("  - {name: lid_h, tag: lid, quantity: z, frame: box}", "  - {name: lid_h, tag: lid, quantity: z}",
     "scene.lid.z: drawn, but no context entry measures it ({tag: lid, quantity: z, frame: box})"),
    ("lid: {size: 0.04}", "lid: {tf: lid_link}", "scene.lid: a tf tag: the simulated camera draws QR codes only"),
    ("target: {tag: lid,", "target: {tag: cup,", "teach.target.tag: 'cup' is not one of the placed tags (box, lid)"),
    ("target: {tag: lid,", "target: {", "teach.target: missing key 'tag'"),
    ("offset: [0.0, 0.0, 0.10]}", "offset: [0.0, 0.10]}", "teach.target.offset: must be a list of 3 numbers"),
    ("approach: [0.0, 0.0, 0.05]", "approach: [0.0, 0.0, 5.0]", "teach.approach: more than 2 m from its tag"),
    ("duration: [4, 6]", "duration: [6, 4]", "teach.duration: [6, 4] s is not a range inside (0, 120]"),
    ("duration: [4, 6]", "duration: 0", "teach.duration: [0, 0] s is not a range inside (0, 120]"),
    ("noise: 0.002", "noise: -0.002", "teach.noise: -0.002 m is outside [0, 0.1]"),
    ("noise: 0.002", "speed: 2", "teach.speed: unknown key (known: target, approach, duration, noise)"),
]


@pytest.mark.parametrize("old, new, expect", SCENE_MISTAKES, ids=[m[2][:40] for m in SCENE_MISTAKES])
def test_each_scene_or_teach_mistake_is_one_line_naming_its_key(old, new, expect):
    assert old in REACH
    with pytest.raises(TF.TaskFileError) as info:
        TF.task_from_yaml(REACH.replace(old, new, 1))
    text = str(info.value)
    assert "\n" not in text and text.startswith("<string>: ") and expect in text, text


def test_the_reach_reward_and_a_teach_section_without_a_scene_are_refused():
    no_teach = REACH.split("teach:\n")[0] + "reward: drgmm_core.sim.scoring:reach_reward\n"
    with pytest.raises(TF.TaskFileError, match=r"<string>: reward: drgmm_core.sim.scoring:reach_reward scores the "
                                               r"distance to teach.target: declare a teach section"):
        TF.task_from_yaml(no_teach)
    no_scene = ONE_TAG + "teach: {target: {tag: box}}\n"
    with pytest.raises(TF.TaskFileError, match=r"<string>: scene: must be a mapping of tag -> its placement, got a "
                                               r"list of 0"):
        TF.task_from_yaml(ONE_TAG + "scene: []\n")
    with pytest.raises(TF.TaskFileError, match=r"<string>: teach: needs a scene section"):
        TF.task_from_yaml(no_scene)


def test_the_documented_simulation_example_is_a_valid_task_file():
    """docs/tasks.md's task in simulation parses, with its scene and teacher, and the generic reward."""
    from pathlib import Path

    doc = (Path(__file__).resolve().parents[2] / "docs" / "tasks.md").read_text()
    example = doc.split("## A task in simulation", 1)[1].split("```yaml\n", 1)[1].split("```", 1)[0]
    task = TF.task_from_yaml(example, "docs/tasks.md")
    assert task.reward == TF.REACH_REWARD and [p.tag for p in task.scene] == ["box"]
    assert task.teach == TF.Teach("box", (0.0, 0.0, 0.1), (0.0, 0.0, 0.08), (4.0, 6.0), 0.003)
    assert all(f"`{k}`" in doc for k in (*TF.PLACEMENT_COORDS, "frame", "target", "approach", "duration", "noise"))
