//! PPO's gradient step on host copies of the actor and critic: what [`crate::ppo`]'s update
//! runs on the flex backend (where its bits are Burn's).
//!
//! The same step as [`crate::ppo::gradient_step`] — forward, [`host_loss_head`], backward,
//! global-norm clipping and Adam — with the networks' passes by [`pbrl_nn::host_mlp`] instead
//! of Burn's autodiff graph, and the optimiser on the host copies
//! ([`HostAdam::step_host`]). Each part computes the bits Burn's flex backend computes, so a
//! cell's results do not depend on which of the two ran (`tests/correctness.rs` holds an
//! update's parameters to the Burn path's bit for bit). The copies are made once per update
//! ([`HostNets::from_agent`]) and written back once ([`HostNets::write_into`]).

use crate::agent::{ActionSpec, Agent};
use crate::config::PpoConfig;
use crate::loss::{Targets, host_loss_head};
use crate::ppo::StepStats;
use burn::module::ParamId;
use pbrl_nn::floats;
use pbrl_nn::host_adam::{HostAdam, HostParam};
use pbrl_nn::host_mlp::{HostMlp, Tape, with_values};

/// The agent's parameters on the host, with the buffers of a training pass.
#[derive(Debug, Clone)]
pub struct HostNets {
    actor: HostMlp,
    critic: HostMlp,
    /// `actor_logstd` (continuous actions), with its id.
    log_std: Option<(ParamId, Vec<f32>)>,
    spec: ActionSpec,
    actor_tape: Tape,
    critic_tape: Tape,
}

impl HostNets {
    /// Host copies of `agent`'s networks, or `None` where [`HostMlp`] does not apply.
    pub fn from_agent(agent: &Agent) -> Option<Self> {
        Some(HostNets {
            actor: HostMlp::from_mlp(&agent.actor)?,
            critic: HostMlp::from_mlp(&agent.critic)?,
            log_std: agent.log_std.as_ref().map(|p| (p.id, floats(p.val()))),
            spec: agent.spec(),
            actor_tape: Tape::default(),
            critic_tape: Tape::default(),
        })
    }

    /// `agent` (the one these copies came from) with the copies' values.
    pub fn write_into(&self, mut agent: Agent) -> Agent {
        agent.actor = self.actor.write_into(agent.actor);
        agent.critic = self.critic.write_into(agent.critic);
        if let (Some(p), Some((id, v))) = (agent.log_std.take(), &self.log_std) {
            assert_eq!(p.id, *id, "write_into: another agent");
            agent.log_std = Some(with_values(p, v));
        }
        agent
    }

    /// One gradient step on the minibatch `obs` (row-major), `actions` (row by row, an index as
    /// a float for discrete actions) and `targets`, at learning rate `lr`.
    pub fn gradient_step(
        &mut self,
        adam: &mut HostAdam,
        obs: &[f32],
        actions: &[f32],
        targets: &Targets,
        cfg: &PpoConfig,
        lr: f64,
    ) -> StepStats {
        let out = self.actor.forward(obs, &mut self.actor_tape);
        let value = self.critic.forward(obs, &mut self.critic_tape);
        let head = host_loss_head(
            self.spec,
            out,
            value,
            self.log_std.as_ref().map(|(_, v)| &v[..]),
            actions,
            targets,
            cfg,
        );
        self.actor.backward(&mut self.actor_tape, &head.d_out);
        self.critic.backward(&mut self.critic_tape, &head.d_value);
        // The agent's visiting order: actor, critic, log-std.
        let log_std = self.log_std.as_mut().map(|(id, v)| HostParam {
            id: *id,
            value: &mut v[..],
            grad: &head.d_log_std[..],
        });
        let params = self
            .actor
            .params_with_grads(&self.actor_tape)
            .chain(self.critic.params_with_grads(&self.critic_tape))
            .chain(log_std);
        adam.step_host(lr, params, Some(cfg.max_grad_norm));
        StepStats {
            loss: head.loss,
            policy_loss: head.pg_loss,
            value_loss: head.v_loss,
            entropy: head.entropy,
            logratio: head.logratio,
        }
    }
}
