//! Myer-Cotton grading (Myer, O'Connor and Cotton, 1994) from the percentage of
//! obstruction: I ≤ 50 %, II 51–70 %, III 71–99 %, IV no detectable lumen.

use serde::Serialize;

#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
pub enum MyerCotton {
    I,
    II,
    III,
    IV,
}

impl MyerCotton {
    /// Grade from PSA in percent; `lumen` false means no detectable lumen (grade IV).
    pub fn from_psa(psa_pct: f64, lumen: bool) -> Self {
        if !lumen {
            Self::IV
        } else if psa_pct <= 50.0 {
            Self::I
        } else if psa_pct <= 70.0 {
            Self::II
        } else {
            Self::III
        }
    }

    /// The grade as an integer, 1–4.
    pub fn number(&self) -> u8 {
        match self {
            Self::I => 1,
            Self::II => 2,
            Self::III => 3,
            Self::IV => 4,
        }
    }

    pub fn label(&self) -> &'static str {
        match self {
            Self::I => "I",
            Self::II => "II",
            Self::III => "III",
            Self::IV => "IV",
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn grade_boundaries() {
        assert_eq!(MyerCotton::from_psa(0.0, true), MyerCotton::I);
        assert_eq!(MyerCotton::from_psa(50.0, true), MyerCotton::I);
        assert_eq!(MyerCotton::from_psa(50.01, true), MyerCotton::II);
        assert_eq!(MyerCotton::from_psa(70.0, true), MyerCotton::II);
        assert_eq!(MyerCotton::from_psa(70.5, true), MyerCotton::III);
        assert_eq!(MyerCotton::from_psa(99.9, true), MyerCotton::III);
        assert_eq!(MyerCotton::from_psa(100.0, false), MyerCotton::IV);
        assert_eq!(MyerCotton::IV.label(), "IV");
    }
}
