//! The reference `reward_machines` code reads our RM text export: its loader
//! `eval`s line 0 (initial state), line 1 (terminal states) and each
//! transition line as Python. Python runs the same evaluation here, and the
//! transitions it finds are the graph's (each pair once, with our rewards).

use std::process::Command;

use dqrm_e2e::workspace_root;
use dqrm_shared::rm::{RewardMachine, RmState};

const LOADER: &str = r#"
import sys
lines = [l.rstrip() for l in open(sys.argv[1])]
u0 = eval(lines[0]); terminal = eval(lines[1])
class ConstantRewardFunction:
    def __init__(self, c): self.c = c
delta = {}
for e in lines[2:]:
    u1, u2, dnf, rf = eval(e)
    assert (u1, u2) not in delta, "transition overwritten"
    delta[(u1, u2)] = (dnf, rf.c)
print(u0, terminal, len(delta))
for (u1, u2), (dnf, c) in sorted(delta.items()):
    print(u1, u2, repr(c))
"#;

#[test]
fn python_evaluates_the_reference_export_like_the_reference_loader() {
    let text =
        std::fs::read_to_string(workspace_root().join("shared/tests/fixtures/rm-kitting-v1.json")).expect("fixture");
    let rm = RewardMachine::from_json(&text).expect("loads");
    let path = std::env::temp_dir().join(format!("dqrm-ref-{}.txt", std::process::id()));
    std::fs::write(&path, rm.to_reference_text()).expect("write");
    let out = Command::new("python3").args(["-c", LOADER]).arg(&path).output().expect("python3 runs");
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let stdout = String::from_utf8_lossy(&out.stdout);
    let mut lines = stdout.lines();
    // 24 demonstrated edges plus 19 self-loops of non-goal states.
    assert_eq!(lines.next(), Some("0 [6] 43"));
    for line in lines {
        let v: Vec<&str> = line.split(' ').collect();
        let (a, b): (u32, u32) = (v[0].parse().expect("u1"), v[1].parse().expect("u2"));
        let c: f32 = v[2].parse().expect("reward");
        assert_eq!(c, rm.shaped_reward(RmState::Known(a), RmState::Known(b)), "{line}");
    }
}
