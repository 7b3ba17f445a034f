//! The salts of the simulator's random streams, in one place.
//!
//! An episode has one seed; each thing drawn at random (a start scene, a banana, the actuation
//! noise of a world, an expert's choices, the eye tracker) draws from its own stream, seeded with
//! the episode seed (or the shared banana seed) XOR a salt of this table. Separate streams keep one
//! draw from shifting another: the actuation noise does not change when a scene draws one more
//! number, and a banana shared between episodes ([`crate::tasks::TaskConfig::banana_seed`]) stays
//! the same whatever the episode draws. The values are arbitrary but fixed: changing one changes
//! every episode that uses its stream.

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

/// A salt: which stream a seed is turned into.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[repr(u64)]
pub(crate) enum Salt {
    // World actuation streams (`WorldConfig::seed`), one per start scene.
    /// PickCoin's world.
    PickCoinWorld = 0x5eed_ac70,
    /// GraspBanana's and PickUp's world (the banana on the table).
    TableBananaWorld = 0x5eed_b0a7,
    /// GraspNeck's world.
    GraspNeckWorld = 0x5eed_ba7a,
    /// PeelNeck's world.
    PeelNeckWorld = 0x5eed_9ec4,
    /// The world of the peeling subtasks (ReachRight to PeelLeft).
    PeelingWorld = 0x5eed_9ee1,
    /// SupportRight's and SupportLeft's world.
    SupportWorld = 0x5eed_b0e1,
    /// Move's world.
    MoveWorld = 0x5eed_b0e2,

    // Scene streams.
    /// SupportRight's scene: the episode seed itself.
    SupportRightScene = 0,
    /// SupportLeft's scene (bit 40 flipped, so that the two Support* scenes of one seed differ).
    SupportLeftScene = 1 << 40,
    /// Move's scene.
    MoveScene = 0x0b0e_1000,
    /// A banana shape shared between episodes (GraspBanana, PickUp, GraspNeck with
    /// `banana_seed`), from the banana seed.
    SharedBananaShape = 0x5a4e_ba7a,
    /// PeelNeck's banana, strips and distractors, from the banana seed.
    PeelNeckBanana = 0x9ec4_ba7a,
    /// The banana, strips and distractors of the peeling subtasks, from the banana seed.
    PeelingBanana = 0xba7a_7ee1,
    /// The banana's Reposition (roll and lift), from the banana seed.
    Repose = 0x4e90_5e00,

    // Expert streams (with the right hand's start where the subtask draws one).
    /// PeelNeck's grasp and expert.
    PeelNeckExpert = 0x9ec4_0417,
    /// ReachRight's hand start and expert.
    ReachRightExpert = 0x7eac_4419,
    /// ReachLeft's hand start and expert.
    ReachLeftExpert = 0x7eac_1ef7,
    /// PeelRight's expert.
    PeelRightExpert = 0x9ee1_0417,
    /// PeelLeft's expert.
    PeelLeftExpert = 0x9ee1_1ef7,
    /// Reposition's right-hand park and expert.
    RepositionExpert = 0x4e90_0417,

    // The consecutive run (`tasks::consecutive`), each XOR the subtask's index << 40.
    /// The peel model attached after Push*.
    ConsecutivePeelModel = 0x9ee1_a77a,
    /// The flaps opened after PeelNeck.
    ConsecutiveFlaps = 0xf1a9_0be0,
    /// Each subtask's expert.
    ConsecutiveExpert = 0xe4be_7000,

    // Collection.
    /// The synthetic eye tracker of an episode (`collect::run_episode`).
    EyeTracker = 0xe7e_7ac4,
    /// How many of an episode's reactive ticks go uncorrected (`CollectConfig::uncorrected_ticks`).
    Uncorrected = 0x0c0_44ec7,
}

impl Salt {
    /// `seed` salted: the seed of this stream.
    pub(crate) const fn of(self, seed: u64) -> u64 {
        seed ^ self as u64
    }

    /// The random stream of `seed` salted.
    pub(crate) fn rng(self, seed: u64) -> ChaCha8Rng {
        ChaCha8Rng::seed_from_u64(self.of(seed))
    }
}

#[cfg(test)]
mod tests {
    use super::Salt;

    #[test]
    fn salting_is_an_xor() {
        assert_eq!(Salt::PickCoinWorld.of(0), 0x5eed_ac70);
        assert_eq!(Salt::SupportRightScene.of(42), 42);
        assert_eq!(Salt::SupportLeftScene.of(3), 3 ^ (1 << 40));
        assert_eq!(Salt::MoveScene.of(Salt::MoveScene.of(9)), 9);
    }
}
