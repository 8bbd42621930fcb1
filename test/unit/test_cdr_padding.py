"""Issue 24 item 10: CDR padding zeroed, so a composed run's bag has the bytes of a
separate-process run's (not just equal fields).

rclpy's ``serialize_message`` leaves the alignment gaps between fields as its buffer had
them; the composed path (``stack``'s intra-process delivery to a raw subscription, the
scenario recorder's) serialized with it, so ``control/tau`` bytes 30-35 (the gap after the
frame id ``base_link_frd``) differed from the separate-process run's. ``zero_cdr_padding``
writes zeros into the gaps only:

1. every type the scenario records, with random values and strings / sequences of several
   lengths: the result deserializes (rclpy) to the same message and equals rosbags'
   serialization of it (rosbags writes zero padding), trailing bytes zero;
2. garbage put into the known gaps of WrenchStamped, Odometry and JointState is zeroed,
   every other byte kept;
3. a type without a layout, and bytes that do not fit the layout, come back unchanged.
The composed-against-separate bytes of whole runs: ``test_stack.py``.
"""

from __future__ import annotations

import random

import pytest
from rclpy.serialization import deserialize_message, serialize_message

from marine_gnc.bags import jazzy_typestore, zero_cdr_padding


def _type_name(cls) -> str:
    return f'{cls.__module__.split(".")[0]}/msg/{cls.__name__}'


def _fill(msg, rng: random.Random, depth: int = 0):
    """Random values in every field; strings of 0-9 characters, sequences of 0-3."""
    for name, typ in msg.get_fields_and_field_types().items():
        value = getattr(msg, name)
        if typ == 'string':
            setattr(msg, name, ''.join(rng.choice('abcxyz_') for _ in range(rng.randrange(10))))
        elif typ in ('double', 'float'):
            setattr(msg, name, rng.uniform(-1e3, 1e3))
        elif typ in ('int32', 'int64', 'int16', 'int8'):
            setattr(msg, name, rng.randrange(-100, 100))
        elif typ in ('uint32', 'uint64', 'uint16', 'uint8', 'octet', 'byte'):
            setattr(msg, name, rng.randrange(0, 100) if typ not in ('octet', 'byte')
                    else bytes([rng.randrange(256)]))
        elif typ == 'boolean':
            setattr(msg, name, rng.random() < 0.5)
        elif typ.startswith('sequence<string'):
            setattr(msg, name, [''.join(rng.choice('ab') for _ in range(rng.randrange(5)))
                                for _ in range(rng.randrange(4))])
        elif typ.startswith('sequence<double') or typ.startswith('sequence<float'):
            setattr(msg, name, [rng.uniform(-1, 1) for _ in range(rng.randrange(4))])
        elif typ.startswith('double[') or typ.startswith('float['):
            setattr(msg, name, [rng.uniform(-1, 1) for _ in range(len(value))])
        elif typ.startswith('sequence<') and depth < 3:     # of messages (Path poses)
            proto = _element(msg, name)
            setattr(msg, name, [_fill(type(proto)(), rng, depth + 1)
                                for _ in range(rng.randrange(3))])
        elif hasattr(value, 'get_fields_and_field_types'):
            _fill(value, rng, depth + 1)
    return msg


def _element(msg, name):
    """A message of the element type of the sequence field ``name``."""
    import importlib
    slot = msg.SLOT_TYPES[list(msg.get_fields_and_field_types()).index(name)]
    t = slot.value_type
    mod = importlib.import_module('.'.join(t.namespaces))
    return getattr(mod, t.name)()


def _recorded_types() -> list:
    from marine_gnc.nodes.scenario import CRAFT_RECORDED, RECORDED
    from sensor_msgs.msg import JointState
    return sorted({*RECORDED.values(), *CRAFT_RECORDED.values(), JointState},
                  key=lambda c: c.__name__)


@pytest.mark.parametrize('cls', _recorded_types(), ids=lambda c: c.__name__)
def test_padding_zeroed_fields_kept_for_every_recorded_type(cls):
    ts = jazzy_typestore()
    name = _type_name(cls)
    rng = random.Random(7)
    for _ in range(60):
        msg = _fill(cls(), rng)
        raw = serialize_message(msg)
        z = zero_cdr_padding(raw, name)
        assert len(z) == len(raw)
        assert deserialize_message(z, cls) == msg
        canon = bytes(ts.serialize_cdr(deserialize_message_rosbags(ts, z, name), name))
        assert z[:len(canon)] == canon and not any(z[len(canon):]), (name, raw.hex())


def deserialize_message_rosbags(ts, raw: bytes, name: str):
    """rosbags' message of ``raw``, trailing bytes accepted (as BagReader does)."""
    msgdef = ts.get_msgdef(name)
    return msgdef.deserialize_cdr_le(memoryview(raw)[4:], 0, msgdef.cls, ts)[0]


def test_garbage_in_the_known_gaps_is_zeroed_and_nothing_else_changes():
    from geometry_msgs.msg import WrenchStamped
    from nav_msgs.msg import Odometry
    from sensor_msgs.msg import JointState
    w = WrenchStamped()
    w.header.frame_id = 'base_link_frd'         # 14 bytes with NUL: body 12 + 14 = 26 -> 32
    w.wrench.force.x = 1.5
    o = Odometry()
    o.header.frame_id, o.child_frame_id = 'map_ned', ''    # child NUL at 28, gap 29-35
    j = JointState()
    j.name = ['a', 'bb']        # gaps after the empty frame id's NUL, 'a\0' and 'bb\0'
    j.position = [1.0, 2.0]
    cases = [(w, range(30, 36)), (o, range(29, 36)), (j, [17, 18, 19, 30, 31, 39])]
    for msg, gaps in cases:
        raw = bytearray(serialize_message(msg))
        for i in gaps:
            raw[i] = 0xA5
        z = zero_cdr_padding(bytes(raw), _type_name(type(msg)))
        assert [z[i] for i in gaps] == [0] * len(gaps), type(msg).__name__
        assert all(z[i] == raw[i] for i in range(len(raw)) if i not in gaps and
                   i < len(z) - 8), type(msg).__name__
        assert deserialize_message(z, type(msg)) == msg


def test_unknown_types_and_bytes_that_do_not_fit_are_returned_unchanged():
    from nav_msgs.msg import Odometry
    raw = serialize_message(Odometry())
    assert zero_cdr_padding(raw, 'no_pkg/msg/Nothing') == raw
    assert zero_cdr_padding(raw[:30], 'nav_msgs/msg/Odometry') == raw[:30]
    assert zero_cdr_padding(b'', 'nav_msgs/msg/Odometry') == b''


def _runner_bag(tmp, composed: bool, duration: float = 20.0) -> dict:
    """dp_demo through the scenario runner; {(topic, bag time): CDR bytes} of its bag."""
    import subprocess
    import sys
    from pathlib import Path
    from marine_gnc.bags import BagReader
    repo = Path(__file__).resolve().parents[2]
    out = tmp / ('composed' if composed else 'separate')
    proc = subprocess.run([sys.executable, '-m', 'marine_gnc.nodes.scenario', 'dp_demo',
                           '--output', str(out), '--duration', str(duration), '--quiet',
                           '--no-plot'] + (['--composed'] if composed else []),
                          capture_output=True, text=True, timeout=900, cwd=repo)
    assert (out / 'bag' / 'metadata.yaml').exists(), proc.stdout[-2000:] + proc.stderr[-2000:]
    with BagReader(out / 'bag') as r:
        names = set(r.topics())
        msgs = {(topic, t): bytes(raw) for topic, _, t, raw in r.raw_messages(
            ['ground_truth/odom', 'actuators/command', 'control/tau', 'state/odom'])}
    assert names and all(n.startswith('/') for n in names), names
    return msgs


@pytest.mark.slow
def test_composed_and_separate_runner_bags_have_equal_bytes(tmp_path):
    """dp_demo for 20 s through the runner, --composed and four processes: the ground
    truth, commands, tau and estimates in the two bags are equal byte for byte (padding
    included), and every topic name in both bags is absolute."""
    composed = _runner_bag(tmp_path, True)
    separate = _runner_bag(tmp_path, False)
    assert set(composed) == set(separate) and len(composed) > 600
    differ = sorted(k for k in composed if composed[k] != separate[k])
    by_topic: dict = {}
    for topic, _ in composed:
        by_topic[topic] = by_topic.get(topic, 0) + 1
    print(f'\n{len(composed)} messages compared {by_topic}; {len(differ)} differ in bytes')
    assert differ == [], differ[:5]
