#!/usr/bin/env python3
"""The PyTorch peer's training step (../shared/peers/torch_fcn_step.py, unchanged and
imported) on DQRM Lab's CPU network as it runs at a larger camera: the peer's own residual
blocks and stages, plus what the peer's network lacks and ours has --

  --stride S  each S x S patch of the input folded into channels (space-to-depth) and
              embedded by a 1x1 stem; the head gives S*S values per position, unfolded back
              (depth-to-space), so the heatmap keeps every input pixel (FcnConfig::stride);
  --skips     the decoder adds the encoder's features of the same resolution after each x2
              upsampling (FcnConfig::skips).

Every other flag is the peer's (--res, --in-ch, --base, --blocks, --batch, --reps, --threads,
--channels-last); so are the step, the timing and the JSON lines, which gain "stride" and
"skips". Usage: torch_fcn_preset.py --stride 4 --skips --res 320x160 --base 8 --blocks 1"""
import argparse, contextlib, io, json, os, sys

sys.path.insert(0, os.environ.get("PEERS_DIR", os.path.join(os.path.dirname(__file__), "..", "..", "shared", "peers")))
import torch, torch.nn as nn, torch.nn.functional as F  # noqa: E402
import torch_fcn_step as peer  # noqa: E402


class Preset(nn.Module):
    def __init__(self, in_ch, c, blocks, stride, skips):
        super().__init__()
        s, seq = stride, lambda layers: nn.Sequential(*layers)
        self.s, self.skips = s, skips
        self.stem = nn.Conv2d(in_ch * s * s, c, 1) if s > 1 else nn.Conv2d(in_ch, c, 3, padding=1)
        self.enc = nn.ModuleList([seq(peer.stage(c, c, 3, 1, blocks)), seq(peer.stage(c, 2 * c, 3, 2, blocks)),
                                  seq(peer.stage(2 * c, 4 * c, 3, 2, blocks)), seq(peer.stage(4 * c, 8 * c, 3, 2, blocks))])
        self.bottleneck = seq(peer.stage(8 * c, 4 * c, 3, 1, blocks))
        self.dec = nn.ModuleList([seq(peer.stage(4 * c, 2 * c, 3, 1, blocks)), seq(peer.stage(2 * c, c, 3, 1, blocks)),
                                  seq(peer.stage(c, s * s, 3, 1, blocks, mid=max(4, c // 4, s * s), relu=False))])
        self.up = nn.ModuleList([nn.Upsample(scale_factor=2, mode="bilinear", align_corners=False) for _ in range(3)])

    def fold(self, x):
        """Each s x s patch into channels, ordered (row, column, channel) as ours (written
        out: torch 2.15's pixel_unshuffle aborts on channels-last tensors)."""
        b, c, h, w, s = *x.shape, self.s
        x = x.reshape(b, c, h // s, s, w // s, s).permute(0, 3, 5, 1, 2, 4)
        return x.reshape(b, s * s * c, h // s, w // s).contiguous(memory_format=self.fmt)

    def unfold(self, x):
        b, _, h, w, s = *x.shape, self.s
        return x.reshape(b, s, s, h, w).permute(0, 3, 1, 4, 2).reshape(b, 1, h * s, w * s)

    def forward(self, x):
        self.fmt = torch.channels_last if x.is_contiguous(memory_format=torch.channels_last) else torch.contiguous_format
        if self.s > 1:
            x = self.fold(x)
        x = F.relu(self.stem(x))
        kept = []
        for i, stage in enumerate(self.enc):
            x = stage(x)
            if self.skips and i < 3:
                kept.append(x)
        x = self.bottleneck(x)
        for up, stage in zip(self.up, self.dec):
            x = up(x)
            if kept:
                x = x + kept.pop()
            x = stage(x)
        return self.unfold(x) if self.s > 1 else x  # (B, 1, H, W)


def main():
    ap = argparse.ArgumentParser(add_help=False)
    ap.add_argument("--stride", type=int, default=1, choices=(1, 2, 4))
    ap.add_argument("--skips", action="store_true")
    ours, rest = ap.parse_known_args()
    peer.fcn = lambda in_ch, c, blocks: Preset(in_ch, c, blocks, ours.stride, ours.skips)
    sys.argv = [sys.argv[0]] + rest
    out = io.StringIO()
    with contextlib.redirect_stdout(out):
        peer.main()
    for line in out.getvalue().splitlines():
        if line.startswith("{"):
            print(json.dumps({**json.loads(line), "stride": ours.stride, "skips": ours.skips}), flush=True)
        else:
            print(line)


if __name__ == "__main__":
    main()
