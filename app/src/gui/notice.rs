//! What the console tells the therapist: a [`Notice`], and the [`Refusal`] that an action
//! returns when it is refused or fails (the one handler turns it into an error notice).

/// A message for the therapist.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum Notice {
    /// Information.
    Info(String),
    /// Something went wrong or was refused.
    Error(String),
}

/// Why an action was refused or failed, in the therapist's words.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Refusal(pub String);

impl Refusal {
    /// The refusal `why`.
    pub fn new(why: impl Into<String>) -> Self {
        Self(why.into())
    }
}

/// What an action returns: done, or refused with the reason.
pub type Outcome = Result<(), Refusal>;

/// The refusal `why`, as an outcome.
///
/// # Errors
/// Always: it is the refusal.
pub fn refuse<T>(why: impl Into<String>) -> Result<T, Refusal> {
    Err(Refusal::new(why))
}
