//! The look of a scene picture: colours and stroke widths per element kind (widths in pixels
//! at a 1000 px map panel; they scale with the panel).

use scene::{LaneType, ObjectType, RoadLineType};

use crate::color::Rgb;

pub const BACKGROUND: Rgb = Rgb::hex(0xffffff);
pub const MAP_BACKGROUND: Rgb = Rgb::hex(0xf6f6f4);
pub const PANEL_BORDER: Rgb = Rgb::hex(0x8a8a8a);
pub const TEXT: Rgb = Rgb::hex(0x1a1a1a);
pub const TEXT_MUTED: Rgb = Rgb::hex(0x5f5f5f);

pub const DRIVABLE_FILL: Rgb = Rgb::hex(0xe4e5e8);
pub const DRIVEWAY_FILL: Rgb = Rgb::hex(0xe9eaee);
pub const DRIVEWAY_STROKE: Rgb = Rgb::hex(0xb9bcc4);
pub const LANE: Rgb = Rgb::hex(0xb4bfd0);
pub const BIKE_LANE: Rgb = Rgb::hex(0x8cc991);
pub const ROAD_LINE_WHITE: Rgb = Rgb::hex(0x8f8f8f);
pub const ROAD_LINE_YELLOW: Rgb = Rgb::hex(0xe0a100);
pub const ROAD_LINE_UNKNOWN: Rgb = Rgb::hex(0xb0b0b0);
pub const ROAD_EDGE: Rgb = Rgb::hex(0x2f2f2f);
pub const CROSSWALK_STRIPE: Rgb = Rgb::hex(0x9a9a9a);
pub const CROSSWALK_STROKE: Rgb = Rgb::hex(0x6e6e6e);
pub const SPEED_BUMP_STRIPE: Rgb = Rgb::hex(0xe8961e);
pub const SPEED_BUMP_STROKE: Rgb = Rgb::hex(0xb86e0a);
pub const STOP_SIGN: Rgb = Rgb::hex(0xd32f2f);

pub const STATIC_AGENT: Rgb = Rgb::hex(0xa3a3a3);
pub const GT_FUTURE: Rgb = Rgb::hex(0x141414);

pub const LANE_W: f64 = 1.1;
pub const ROAD_LINE_W: f64 = 1.5;
pub const ROAD_EDGE_W: f64 = 2.4;
pub const POLYGON_STROKE_W: f64 = 0.9;
pub const AGENT_STROKE_W: f64 = 1.0;
pub const TARGET_STROKE_W: f64 = 2.2;
pub const PAST_W: f64 = 2.2;
pub const FUTURE_W: f64 = 2.2;
pub const MODE_W: f64 = 2.8;
pub const STOP_SIGN_R: f64 = 6.0;

/// Base font sizes (px at a 1000 px panel).
pub const FONT_TITLE: f64 = 26.0;
pub const FONT_SUBTITLE: f64 = 15.0;
pub const FONT_HEADER: f64 = 16.0;
pub const FONT_ENTRY: f64 = 14.0;
pub const FONT_SMALL: f64 = 12.0;

/// The fill of an agent of `t` that moves.
pub fn agent_colour(t: ObjectType) -> Rgb {
    match t {
        ObjectType::Vehicle => Rgb::hex(0x1f6fc5),
        ObjectType::Pedestrian => Rgb::hex(0xe8590c),
        ObjectType::Cyclist => Rgb::hex(0x2b9a3f),
        ObjectType::Other => Rgb::hex(0x9c36b5),
        ObjectType::Unset => Rgb::hex(0x7d6b5d),
    }
}

/// Colour of a lane centre line.
pub fn lane_colour(t: LaneType) -> Rgb {
    match t {
        LaneType::BikeLane => BIKE_LANE,
        _ => LANE,
    }
}

/// How a road line is drawn.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub struct LineLook {
    pub yellow: bool,
    pub broken: bool,
    pub double: bool,
    pub unknown: bool,
}

impl LineLook {
    pub fn of(t: RoadLineType) -> Self {
        use RoadLineType::*;
        let (yellow, broken, double) = match t {
            Unknown => (false, false, false),
            BrokenSingleWhite => (false, true, false),
            SolidSingleWhite => (false, false, false),
            SolidDoubleWhite => (false, false, true),
            BrokenSingleYellow => (true, true, false),
            BrokenDoubleYellow => (true, true, true),
            SolidSingleYellow => (true, false, false),
            SolidDoubleYellow => (true, false, true),
            // One solid and one broken line: drawn as a double line.
            PassingDoubleYellow => (true, false, true),
        };
        Self {
            yellow,
            broken,
            double,
            unknown: t == Unknown,
        }
    }

    pub fn colour(self) -> Rgb {
        if self.unknown {
            ROAD_LINE_UNKNOWN
        } else if self.yellow {
            ROAD_LINE_YELLOW
        } else {
            ROAD_LINE_WHITE
        }
    }

    /// The legend label.
    pub fn label(self) -> String {
        if self.unknown {
            return "road line (type unknown)".into();
        }
        format!(
            "{} {} {}",
            if self.double { "double" } else { "single" },
            if self.yellow { "yellow" } else { "white" },
            if self.broken { "dashed" } else { "solid" },
        )
    }
}
