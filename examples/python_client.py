"""A robot client of `gcda serve` in Python (grpcio), the way a real robot driver would talk to it.

    pip install grpcio grpcio-tools numpy
    gcda serve --task pick-coin --models RUN &          # in another shell
    python3 examples/python_client.py --endpoint 127.0.0.1:50051 --ticks 5

The stubs are generated at start-up from the committed `crates/gcda_server/proto/gcda/v1/policy.proto`
(no generated code in the repository). This example sends synthetic observations (a grey stereo
image at the server's raw resolution and a resting state); replace `observe()` with your robot's
camera and joint readings, and execute each decision: HOLD, POSE_TARGET (20 floats, absolute
state) or DELTA (14 floats, relative action).
"""
import argparse
import importlib
import os
import sys
import tempfile

import grpc
from grpc_tools import protoc

HERE = os.path.dirname(os.path.abspath(__file__))
PROTO_ROOT = os.path.join(HERE, "..", "crates", "gcda_server", "proto")


def load_stubs():
    out = tempfile.mkdtemp(prefix="gcda_proto_")
    args = ["protoc", f"-I{PROTO_ROOT}", f"--python_out={out}", f"--grpc_python_out={out}",
            os.path.join(PROTO_ROOT, "gcda", "v1", "policy.proto")]
    if protoc.main(args) != 0:
        sys.exit("protoc failed on policy.proto")
    sys.path.insert(0, out)
    return importlib.import_module("gcda.v1.policy_pb2"), importlib.import_module("gcda.v1.policy_pb2_grpc")


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--endpoint", default="127.0.0.1:50051")
    ap.add_argument("--token", default=os.environ.get("GCDA_TOKEN"))
    ap.add_argument("--ticks", type=int, default=5)
    args = ap.parse_args()
    pb, rpc = load_stubs()
    channel = grpc.insecure_channel(args.endpoint, options=[("grpc.max_send_message_length", 8 << 20),
                                                            ("grpc.max_receive_message_length", 8 << 20)])
    stub = rpc.PolicyStub(channel)
    meta = [("authorization", f"Bearer {args.token}")] if args.token else []
    info = stub.Info(pb.InfoRequest(), metadata=meta)
    print(f"server: gcda {info.gcda_version}, task {info.task}, subtasks {list(info.subtasks)}, "
          f"preset {info.preset} ({info.raw_width}x{info.raw_height})")

    w, h = info.raw_width, info.raw_height
    grey = bytes([128]) * (w * h * 3)
    # A resting state: both arms at 0.4 m height, identity orientation (cos 1, sin 0), gripper open.
    arm = [0.0, 0.4, 0.4, 1.0, 0.0, 1.0, 0.0, 1.0, 0.0, 0.0]

    def observe(t):
        return pb.Observation(timestamp_secs=t * 0.2,
                              left=pb.Image(width=w, height=h, rgb=grey),
                              right=pb.Image(width=w, height=h, rgb=grey),
                              state=arm + arm, force_torque=[0.0] * 6)

    def observations():
        for t in range(args.ticks):
            yield observe(t)

    for d in stub.Control(observations(), metadata=meta):
        kind = pb.CommandKind.Name(d.kind)
        print(f"step {d.step} {d.subtask or '-'} {d.status}: {kind} {len(d.target)} floats, "
              f"action type {pb.ActionType.Name(d.action_type)}, gaze {[round(g, 1) for g in d.gaze]}, "
              f"{d.decide_ms:.1f} ms, safety events {len(d.safety_events)}")


if __name__ == "__main__":
    main()
