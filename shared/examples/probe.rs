use dqrm_shared::env::{Env, EnvConfig};
use dqrm_shared::episode::{rollout, Source};
use dqrm_shared::task::{OracleOrder, TaskKind};
fn main() {
    for task in TaskKind::ALL {
        let mut env = Env::new(EnvConfig::paper(task), 0);
        let mut o = (task.spec().oracle)(OracleOrder::Arbitrary, 3);
        let ep = rollout(&mut env, o.as_mut(), 3, Source::Oracle { order: OracleOrder::Arbitrary });
        println!("{task}: init {}", ep.initial_features.describe(task.spec().propositions));
        for s in &ep.steps { println!("  {:?} -> {} {:?}", s.action, s.features.describe(task.spec().propositions), s.outcome); }
        for b in env.world().blocks() { println!("  block {:?} {:?} {:?}", b.colour, b.centre, b.rotation); }
        println!("success {} steps {}", ep.success, env.world().sim_steps());
    }
}
