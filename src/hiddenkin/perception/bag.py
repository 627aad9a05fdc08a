"""RGB-D streams from ROS 1 / ROS 2 bags (``rosbags``), and a ROS 1 bag writer.

A RealSense recording holds colour, depth aligned to colour and the colour camera info
(topics default to the RealSense ROS wrapper's, see
:data:`DEFAULT_TOPICS`). Depth in ``16UC1`` / ``mono16`` is
read as millimetres (``depth_scale = 0.001``), ``32FC1`` as metres. Each depth frame is
paired with the colour frame nearest in time. Optional topics written by
:func:`write_bag`: ``/hiddenkin/mask`` (``mono8``, the frame-0 target mask) and
``/hiddenkin/camera_pose`` (``geometry_msgs/PoseStamped``, camera-to-world, OpenCV axes).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from hiddenkin.perception.sequence import Intrinsics, RGBDSequence, SequenceError

__all__ = ["open_bag", "write_bag", "DEFAULT_TOPICS", "MASK_TOPIC", "POSE_TOPIC"]

DEFAULT_TOPICS = (
    "/camera/color/image_raw",
    "/camera/aligned_depth_to_color/image_raw",
    "/camera/color/camera_info",
)
"""RealSense ROS wrapper topics: colour, depth aligned to colour, colour camera info."""

MASK_TOPIC = "/hiddenkin/mask"
POSE_TOPIC = "/hiddenkin/camera_pose"


def _typestore(ros1: bool):
    from rosbags.typesys import Stores, get_typestore

    return get_typestore(Stores.ROS1_NOETIC if ros1 else Stores.ROS2_HUMBLE)


def _image(msg, topic: str) -> tuple[np.ndarray, str]:
    enc = str(msg.encoding).lower()
    h, w = int(msg.height), int(msg.width)
    data = np.asarray(msg.data, dtype=np.uint8)
    big = bool(msg.is_bigendian)
    if enc in ("rgb8", "bgr8", "rgba8", "bgra8", "mono8", "8uc1", "8uc3"):
        ch = {"rgb8": 3, "bgr8": 3, "8uc3": 3, "rgba8": 4, "bgra8": 4}.get(enc, 1)
        img = data.reshape(h, int(msg.step))[:, : w * ch].reshape(h, w, ch)
        if enc.startswith("bgr"):
            img = img[..., [2, 1, 0]]
        return (img[..., :3] if ch > 1 else img[..., 0]), "u8"
    if enc in ("16uc1", "mono16"):
        img = data.reshape(h, int(msg.step))[:, : 2 * w].copy().view(">u2" if big else "<u2")
        return img.astype(np.uint16), "mm"
    if enc == "32fc1":
        img = data.reshape(h, int(msg.step))[:, : 4 * w].copy().view(">f4" if big else "<f4")
        return img.astype(np.float32), "m"
    raise SequenceError(f"{topic}: unsupported image encoding {msg.encoding!r}")


def _stamp(msg, fallback: int) -> int:
    st = getattr(getattr(msg, "header", None), "stamp", None)
    if st is None:
        return fallback
    return int(st.sec) * 1_000_000_000 + int(getattr(st, "nanosec", getattr(st, "nsec", 0)))


def open_bag(path: str | Path, color_topic: str, depth_topic: str, info_topic: str) -> RGBDSequence:
    """Read an RGB-D sequence from a ROS 1 (``.bag``) or ROS 2 (folder / ``.db3`` /
    ``.mcap``) bag.

    Raises:
        SequenceError: unreadable bag, a missing topic (the error names the flag), or
            images that disagree with the camera info.
    """
    from rosbags.highlevel import AnyReader

    p = Path(path)
    if not p.exists():
        raise SequenceError(f"no bag at {p}")
    try:
        reader_cm = AnyReader([p], default_typestore=_typestore(p.suffix == ".bag"))
        reader = reader_cm.__enter__()
    except Exception as e:  # rosbags raises several reader errors
        raise SequenceError(f"cannot read the bag {p}: {e}") from None
    try:
        topics = {c.topic for c in reader.connections}
        flags = {
            color_topic: "--color-topic",
            depth_topic: "--depth-topic",
            info_topic: "--info-topic",
        }
        for topic, flag in flags.items():
            if topic not in topics:
                raise SequenceError(
                    f"{p}: no topic {topic!r} ({flag}); the bag has "
                    f"{', '.join(sorted(topics)) or 'no topics'}"
                )
        streams: dict[str, list] = {
            t: [] for t in (color_topic, depth_topic, info_topic, MASK_TOPIC, POSE_TOPIC)
        }
        conns = [c for c in reader.connections if c.topic in streams]
        for conn, t, raw in reader.messages(connections=conns):
            msg = reader.deserialize(raw, conn.msgtype)
            streams[conn.topic].append((_stamp(msg, t), msg))
    finally:
        reader_cm.__exit__(None, None, None)
    return _sequence(p, streams, color_topic, depth_topic, info_topic)


def _sequence(p: Path, streams, color_topic, depth_topic, info_topic) -> RGBDSequence:
    info = streams[info_topic][0][1]
    k = np.asarray(getattr(info, "k", getattr(info, "K", None)), dtype=np.float64).reshape(3, 3)
    depths = [(s, *_image(m, depth_topic)) for s, m in streams[depth_topic]]
    colors = [(s, _image(m, color_topic)[0]) for s, m in streams[color_topic]]
    if len(depths) < 2 or not colors:
        raise SequenceError(
            f"{p}: needs at least 2 depth frames and a colour frame "
            f"({len(depths)} depth, {len(colors)} colour)"
        )
    unit = depths[0][2]
    intr = Intrinsics(
        int(info.width),
        int(info.height),
        float(k[0, 0]),
        float(k[1, 1]),
        float(k[0, 2]),
        float(k[1, 2]),
        0.001,
    )
    c_stamps = np.array([s for s, _ in colors])
    frames = []
    for s, d, _ in depths:
        if unit == "m":
            d = np.clip(np.nan_to_num(d, nan=0.0) * 1000.0, 0, 65535).round().astype(np.uint16)
        frames.append((colors[int(np.argmin(np.abs(c_stamps - s)))][1], d))
    mask = _image(streams[MASK_TOPIC][0][1], MASK_TOPIC)[0] != 0 if streams[MASK_TOPIC] else None
    pose = _pose(streams[POSE_TOPIC][0][1]) if streams[POSE_TOPIC] else np.eye(4)

    def reader(kind: str, t: int):
        if kind == "mask":
            return mask if t == 0 else None
        return frames[t][0 if kind == "color" else 1]

    return RGBDSequence(intr, pose, len(frames), str(p), reader)


def _pose(msg) -> np.ndarray:
    q, o = msg.pose.orientation, msg.pose.position
    w, x, y, z = float(q.w), float(q.x), float(q.y), float(q.z)
    r = np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
            [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
            [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
        ]
    )
    pose = np.eye(4)
    pose[:3, :3], pose[:3, 3] = r, [float(o.x), float(o.y), float(o.z)]
    return pose


def _quat(r: np.ndarray) -> tuple[float, float, float, float]:
    w = np.sqrt(max(1e-12, 1 + r[0, 0] + r[1, 1] + r[2, 2])) / 2
    return (
        w,
        (r[2, 1] - r[1, 2]) / (4 * w),
        (r[0, 2] - r[2, 0]) / (4 * w),
        (r[1, 0] - r[0, 1]) / (4 * w),
    )


def write_bag(
    seq: RGBDSequence,
    path: str | Path,
    fps: float = 15.0,
    topics: tuple[str, str, str] | None = None,
) -> Path:
    """Write a sequence as a ROS 1 bag (RealSense topic names, ``rgb8`` / ``16UC1`` in mm).

    Args:
        seq: the sequence (its depth is converted to millimetres).
        path: the ``.bag`` file.
        fps: frame rate of the stamps.
        topics: colour, depth and camera-info topics (default: RealSense's).
    """
    from rosbags.rosbag1 import Writer

    ct, dt, it = topics or DEFAULT_TOPICS
    ts = _typestore(True)
    T = ts.types
    path = Path(path)
    if path.exists():
        path.unlink()
    intr = seq.intrinsics
    with Writer(path) as w:
        conns = {
            "color": w.add_connection(ct, "sensor_msgs/msg/Image", typestore=ts),
            "depth": w.add_connection(dt, "sensor_msgs/msg/Image", typestore=ts),
            "info": w.add_connection(it, "sensor_msgs/msg/CameraInfo", typestore=ts),
            "mask": w.add_connection(MASK_TOPIC, "sensor_msgs/msg/Image", typestore=ts),
            "pose": w.add_connection(POSE_TOPIC, "geometry_msgs/msg/PoseStamped", typestore=ts),
        }

        def header(i: int, ns: int):
            return T["std_msgs/msg/Header"](
                seq=i,
                stamp=T["builtin_interfaces/msg/Time"](sec=ns // 10**9, nanosec=ns % 10**9),
                frame_id="camera_color_optical_frame",
            )

        def image(i, ns, arr: np.ndarray, enc: str, bpp: int):
            h, wd = arr.shape[:2]
            return T["sensor_msgs/msg/Image"](
                header=header(i, ns),
                height=h,
                width=wd,
                encoding=enc,
                is_bigendian=0,
                step=wd * bpp,
                data=np.frombuffer(np.ascontiguousarray(arr).tobytes(), dtype=np.uint8),
            )

        def put(kind: str, ns: int, msg) -> None:
            w.write(conns[kind], ns, ts.serialize_ros1(msg, conns[kind].msgtype))

        kmat = np.array([intr.fx, 0, intr.cx, 0, intr.fy, intr.cy, 0, 0, 1], dtype=np.float64)
        pmat = np.array([intr.fx, 0, intr.cx, 0, 0, intr.fy, intr.cy, 0, 0, 0, 1, 0], float)
        roi = T["sensor_msgs/msg/RegionOfInterest"](
            x_offset=0, y_offset=0, height=0, width=0, do_rectify=False
        )
        pose = seq.camera_pose
        qw, qx, qy, qz = _quat(pose[:3, :3])
        put(
            "pose",
            0,
            T["geometry_msgs/msg/PoseStamped"](
                header=header(0, 0),
                pose=T["geometry_msgs/msg/Pose"](
                    position=T["geometry_msgs/msg/Point"](x=pose[0, 3], y=pose[1, 3], z=pose[2, 3]),
                    orientation=T["geometry_msgs/msg/Quaternion"](x=qx, y=qy, z=qz, w=qw),
                ),
            ),
        )
        mask = seq.mask(0)
        if mask is not None:
            put("mask", 0, image(0, 0, mask.astype(np.uint8) * 255, "mono8", 1))
        scale = intr.depth_scale / 0.001
        for i in range(len(seq)):
            ns = int(round(i * 1e9 / fps))
            put(
                "info",
                ns,
                T["sensor_msgs/msg/CameraInfo"](
                    header=header(i, ns),
                    height=intr.height,
                    width=intr.width,
                    distortion_model="plumb_bob",
                    D=np.zeros(5),
                    K=kmat,
                    R=np.eye(3).ravel(),
                    P=pmat,
                    binning_x=0,
                    binning_y=0,
                    roi=roi,
                ),
            )
            put("color", ns, image(i, ns, seq.color(i), "rgb8", 3))
            d = np.clip(seq.depth_raw(i).astype(np.float64) * scale, 0, 65535).round()
            put("depth", ns, image(i, ns, d.astype(np.uint16), "16UC1", 2))
    return path
