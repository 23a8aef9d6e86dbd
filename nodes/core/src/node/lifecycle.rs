//! The managed (lifecycle) node of ROS 2, as rcl_lifecycle's default state
//! machine defines it (design.ros2.org, "Managed nodes"): primary states
//! unconfigured, inactive, active, finalized; a transition asked for by
//! `~/change_state` moves the node into its transition state (configuring,
//! activating, ...), the node's hook runs there, and its outcome (success,
//! failure, error) picks the next primary state. An error goes through
//! errorprocessing, whose own hook decides between unconfigured and
//! finalized. A transition not available from the current state is refused
//! and nothing changes, as rcl refuses it.
//!
//! Pure: the state machine only. The executor runs the hooks (issue 28).

use taut_msgs::{State, Transition, TransitionDescription, TransitionEvent};

/// Primary and transition state ids (lifecycle_msgs/msg/State).
pub const UNCONFIGURED: u8 = State::PRIMARY_STATE_UNCONFIGURED;
pub const INACTIVE: u8 = State::PRIMARY_STATE_INACTIVE;
pub const ACTIVE: u8 = State::PRIMARY_STATE_ACTIVE;
pub const FINALIZED: u8 = State::PRIMARY_STATE_FINALIZED;
const CONFIGURING: u8 = State::TRANSITION_STATE_CONFIGURING;
const CLEANINGUP: u8 = State::TRANSITION_STATE_CLEANINGUP;
const SHUTTINGDOWN: u8 = State::TRANSITION_STATE_SHUTTINGDOWN;
const ACTIVATING: u8 = State::TRANSITION_STATE_ACTIVATING;
const DEACTIVATING: u8 = State::TRANSITION_STATE_DEACTIVATING;
const ERRORPROCESSING: u8 = State::TRANSITION_STATE_ERRORPROCESSING;

/// Every state, as `~/get_available_states` lists them.
pub const STATES: [u8; 11] = [
    State::PRIMARY_STATE_UNKNOWN,
    UNCONFIGURED,
    INACTIVE,
    ACTIVE,
    FINALIZED,
    CONFIGURING,
    CLEANINGUP,
    SHUTTINGDOWN,
    ACTIVATING,
    DEACTIVATING,
    ERRORPROCESSING,
];

/// The label ROS 2 gives a state.
pub fn state_label(id: u8) -> &'static str {
    match id {
        UNCONFIGURED => "unconfigured",
        INACTIVE => "inactive",
        ACTIVE => "active",
        FINALIZED => "finalized",
        CONFIGURING => "configuring",
        CLEANINGUP => "cleaningup",
        SHUTTINGDOWN => "shuttingdown",
        ACTIVATING => "activating",
        DEACTIVATING => "deactivating",
        ERRORPROCESSING => "errorprocessing",
        _ => "unknown",
    }
}

/// One edge of the graph: transition `id` (labelled) from state `from` to `to`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Edge {
    pub id: u8,
    pub label: &'static str,
    pub from: u8,
    pub to: u8,
}

const fn edge(id: u8, label: &'static str, from: u8, to: u8) -> Edge {
    Edge {
        id,
        label,
        from,
        to,
    }
}

const SUCCESS: &str = "transition_success";
const FAILURE: &str = "transition_failure";
const ERROR: &str = "transition_error";

/// The default graph: each external transition, then its three outcomes.
pub const GRAPH: [Edge; 25] = [
    edge(
        Transition::TRANSITION_CONFIGURE,
        "configure",
        UNCONFIGURED,
        CONFIGURING,
    ),
    edge(10, SUCCESS, CONFIGURING, INACTIVE),
    edge(11, FAILURE, CONFIGURING, UNCONFIGURED),
    edge(12, ERROR, CONFIGURING, ERRORPROCESSING),
    edge(
        Transition::TRANSITION_CLEANUP,
        "cleanup",
        INACTIVE,
        CLEANINGUP,
    ),
    edge(20, SUCCESS, CLEANINGUP, UNCONFIGURED),
    edge(21, FAILURE, CLEANINGUP, INACTIVE),
    edge(22, ERROR, CLEANINGUP, ERRORPROCESSING),
    edge(
        Transition::TRANSITION_ACTIVATE,
        "activate",
        INACTIVE,
        ACTIVATING,
    ),
    edge(30, SUCCESS, ACTIVATING, ACTIVE),
    edge(31, FAILURE, ACTIVATING, INACTIVE),
    edge(32, ERROR, ACTIVATING, ERRORPROCESSING),
    edge(
        Transition::TRANSITION_DEACTIVATE,
        "deactivate",
        ACTIVE,
        DEACTIVATING,
    ),
    edge(40, SUCCESS, DEACTIVATING, INACTIVE),
    edge(41, FAILURE, DEACTIVATING, ACTIVE),
    edge(42, ERROR, DEACTIVATING, ERRORPROCESSING),
    edge(
        Transition::TRANSITION_UNCONFIGURED_SHUTDOWN,
        "shutdown",
        UNCONFIGURED,
        SHUTTINGDOWN,
    ),
    edge(
        Transition::TRANSITION_INACTIVE_SHUTDOWN,
        "shutdown",
        INACTIVE,
        SHUTTINGDOWN,
    ),
    edge(
        Transition::TRANSITION_ACTIVE_SHUTDOWN,
        "shutdown",
        ACTIVE,
        SHUTTINGDOWN,
    ),
    edge(50, SUCCESS, SHUTTINGDOWN, FINALIZED),
    edge(51, FAILURE, SHUTTINGDOWN, FINALIZED),
    edge(52, ERROR, SHUTTINGDOWN, ERRORPROCESSING),
    edge(60, SUCCESS, ERRORPROCESSING, UNCONFIGURED),
    edge(61, FAILURE, ERRORPROCESSING, FINALIZED),
    edge(62, ERROR, ERRORPROCESSING, FINALIZED),
];

/// The node's work in a transition state.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Hook {
    Configure,
    Cleanup,
    Activate,
    Deactivate,
    Shutdown,
    /// In errorprocessing: recover (success: unconfigured) or not.
    Error,
}

impl Hook {
    fn of(transition_state: u8) -> Self {
        match transition_state {
            CONFIGURING => Self::Configure,
            CLEANINGUP => Self::Cleanup,
            ACTIVATING => Self::Activate,
            DEACTIVATING => Self::Deactivate,
            SHUTTINGDOWN => Self::Shutdown,
            _ => Self::Error,
        }
    }
}

/// What a hook came to (rclcpp's CallbackReturn).
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Outcome {
    Success,
    /// It could not, and nothing is broken: back where it started.
    Failure(String),
    /// Something is broken: errorprocessing.
    Error(String),
}

/// A transition refused: not available from the current state.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Refused {
    pub transition: String,
    pub state: &'static str,
}

impl std::fmt::Display for Refused {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "transition {} is not available from state {}",
            self.transition, self.state
        )
    }
}

/// A node's lifecycle state.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Lifecycle {
    state: u8,
}

impl Default for Lifecycle {
    fn default() -> Self {
        Self {
            state: UNCONFIGURED,
        }
    }
}

impl Lifecycle {
    pub fn state(&self) -> u8 {
        self.state
    }

    /// The transitions `~/change_state` may ask for now.
    pub fn available(&self) -> impl Iterator<Item = &'static Edge> + use<> {
        let at = self.state;
        let external = |e: &&Edge| e.id < 10;
        GRAPH.iter().filter(move |e| e.from == at).filter(external)
    }

    /// Runs transition `id` (or, with id 0, the one labelled `label`, as
    /// rclcpp's change_state takes either): into its transition state, the
    /// hook, out by its outcome, through errorprocessing on an error. The
    /// edges taken in order (for `~/transition_event`), after the
    /// transition's hook's outcome (its reason when it did not succeed).
    pub fn change(
        &mut self,
        id: u8,
        label: &str,
        mut hook: impl FnMut(Hook) -> Outcome,
    ) -> Result<(Outcome, Vec<Edge>), Refused> {
        let start = self
            .available()
            .find(|e| {
                if id != 0 {
                    e.id == id
                } else {
                    e.label == label
                }
            })
            .copied()
            .ok_or_else(|| Refused {
                transition: if id != 0 {
                    id.to_string()
                } else {
                    label.to_string()
                },
                state: state_label(self.state),
            })?;
        let mut changes = vec![start];
        self.state = start.to;
        let mut first = None;
        // At most twice: the transition's hook, then errorprocessing's.
        while !matches!(self.state, UNCONFIGURED | INACTIVE | ACTIVE | FINALIZED) {
            let outcome = hook(Hook::of(self.state));
            let label = match outcome {
                Outcome::Success => SUCCESS,
                Outcome::Failure(_) => FAILURE,
                Outcome::Error(_) => ERROR,
            };
            let out = *GRAPH
                .iter()
                .find(|e| e.from == self.state && e.label == label)
                .expect("every transition state has its three outcomes");
            changes.push(out);
            self.state = out.to;
            first.get_or_insert(outcome);
        }
        Ok((first.expect("a transition state runs its hook"), changes))
    }
}

/// A state as lifecycle_msgs carries it.
pub fn state_msg(id: u8) -> State {
    State {
        id,
        label: state_label(id).into(),
    }
}

/// An edge as lifecycle_msgs/TransitionDescription.
pub fn description(e: &Edge) -> TransitionDescription {
    TransitionDescription {
        transition: Transition {
            id: e.id,
            label: e.label.into(),
        },
        start_state: state_msg(e.from),
        goal_state: state_msg(e.to),
    }
}

/// An edge taken, as lifecycle_msgs/TransitionEvent at `timestamp` [ns].
pub fn event(e: &Edge, timestamp: u64) -> TransitionEvent {
    let d = description(e);
    TransitionEvent {
        timestamp,
        transition: d.transition,
        start_state: d.start_state,
        goal_state: d.goal_state,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn ok(_: Hook) -> Outcome {
        Outcome::Success
    }

    #[test]
    fn a_node_walks_configure_activate_deactivate_cleanup_shutdown() {
        let mut n = Lifecycle::default();
        let mut hooks = Vec::new();
        for (id, state) in [
            (1, INACTIVE),
            (3, ACTIVE),
            (4, INACTIVE),
            (2, UNCONFIGURED),
            (5, FINALIZED),
        ] {
            let (done, changes) = n
                .change(id, "", |h| {
                    hooks.push(h);
                    Outcome::Success
                })
                .unwrap();
            assert_eq!(done, Outcome::Success);
            assert_eq!(n.state(), state);
            // The request into its transition state, then its success.
            assert_eq!(changes.len(), 2);
            assert_eq!(changes[0].id, id);
            assert_eq!(changes[1].label, SUCCESS);
        }
        assert_eq!(
            hooks,
            [
                Hook::Configure,
                Hook::Activate,
                Hook::Deactivate,
                Hook::Cleanup,
                Hook::Shutdown
            ]
        );
        assert_eq!(n.available().count(), 0, "finalized is the end");
    }

    #[test]
    fn a_transition_not_available_is_refused_and_nothing_changes() {
        let mut n = Lifecycle::default();
        let mut ran = false;
        let r = n.change(Transition::TRANSITION_ACTIVATE, "", |_| {
            ran = true;
            Outcome::Success
        });
        assert_eq!(
            r.unwrap_err().to_string(),
            "transition 3 is not available from state unconfigured"
        );
        assert!(!ran);
        assert_eq!(n.state(), UNCONFIGURED);
        // By label too, and an unknown label.
        assert!(n.change(0, "deactivate", ok).is_err());
        assert!(n.change(0, "fly", ok).is_err());
        assert!(n.change(0, "configure", ok).is_ok());
        assert_eq!(n.state(), INACTIVE);
        // Shutdown by label picks the edge of the current state.
        n.change(0, "activate", ok).unwrap();
        let (_, c) = n.change(0, "shutdown", ok).unwrap();
        assert_eq!(c[0].id, Transition::TRANSITION_ACTIVE_SHUTDOWN);
    }

    #[test]
    fn failures_go_back_and_errors_go_through_errorprocessing() {
        let mut n = Lifecycle::default();
        let (done, _) = n
            .change(1, "", |_| Outcome::Failure("no bus".into()))
            .unwrap();
        assert_eq!(done, Outcome::Failure("no bus".into()));
        assert_eq!(n.state(), UNCONFIGURED);
        n.change(1, "", ok).unwrap();
        // An error while activating; errorprocessing recovers: unconfigured.
        let (done, c) = n
            .change(3, "", |h| match h {
                Hook::Activate => Outcome::Error("torque refused".into()),
                _ => Outcome::Success,
            })
            .unwrap();
        assert_eq!(done, Outcome::Error("torque refused".into()));
        let path: Vec<u8> = c.iter().map(|c| c.to).collect();
        assert_eq!(path, [ACTIVATING, ERRORPROCESSING, UNCONFIGURED]);
        // Errorprocessing that cannot recover: finalized.
        n.change(1, "", ok).unwrap();
        n.change(3, "", |h| match h {
            Hook::Activate => Outcome::Error("x".into()),
            _ => Outcome::Failure("y".into()),
        })
        .unwrap();
        assert_eq!(n.state(), FINALIZED);
    }

    #[test]
    fn the_available_transitions_are_rcls() {
        let ids = |n: &Lifecycle| n.available().map(|e| e.id).collect::<Vec<_>>();
        let mut n = Lifecycle::default();
        assert_eq!(ids(&n), [1, 5]);
        n.change(1, "", ok).unwrap();
        assert_eq!(ids(&n), [2, 3, 6]);
        n.change(3, "", ok).unwrap();
        assert_eq!(ids(&n), [4, 7]);
        let d = description(&GRAPH[0]);
        assert_eq!(
            (
                d.transition.label.as_str(),
                d.start_state.label.as_str(),
                d.goal_state.label.as_str()
            ),
            ("configure", "unconfigured", "configuring")
        );
        assert_eq!(STATES.map(state_label).len(), 11);
        assert_eq!(event(&GRAPH[1], 7).goal_state, state_msg(INACTIVE));
    }
}
