//! The Rust tokens of the plan: the value-table enums, one struct per message with its
//! metadata constants and `Message` impl, the bus-wide `BusMessage`, `LAYER`, `network`.

use proc_macro2::{Ident, Literal, Span, TokenStream};
use quote::quote;

use dct_signals::{AttrValue, ByteOrder, MessageDef, SendType, SignalDef, SignalLayout};

use crate::names::const_name;
use crate::plan::{Field, Kind, Msg, Plan, Table};

fn ident(s: &str) -> Ident {
    Ident::new(s, Span::call_site())
}

/// Doc attributes, one a line, each with the space `///` comments have.
fn doc_attrs(text: &str) -> TokenStream {
    let lines = text.lines().map(|l| {
        if l.is_empty() {
            String::new()
        } else {
            format!(" {l}")
        }
    });
    quote!(#(#[doc = #lines])*)
}

fn int<T: Into<i128>>(v: T) -> Literal {
    Literal::i128_unsuffixed(v.into())
}

fn f64_tokens(v: f64) -> TokenStream {
    let lit = Literal::f64_unsuffixed(v.abs());
    if v.is_sign_negative() {
        quote!(-#lit)
    } else {
        quote!(#lit)
    }
}

fn opt_str(v: Option<&str>) -> TokenStream {
    match v {
        Some(s) => quote!(Some(#s)),
        None => quote!(None),
    }
}

fn layout_tokens(l: &SignalLayout) -> TokenStream {
    let (start, size, signed) = (int(l.start_bit), int(l.size), l.signed);
    let order = match l.order {
        ByteOrder::Intel => quote!(crate::ByteOrder::Intel),
        ByteOrder::Motorola => quote!(crate::ByteOrder::Motorola),
    };
    let (factor, offset) = (f64_tokens(l.factor), f64_tokens(l.offset));
    let (min, max) = (f64_tokens(l.min), f64_tokens(l.max));
    quote! {
        crate::SignalLayout {
            start_bit: #start, size: #size, order: #order, signed: #signed,
            factor: #factor, offset: #offset, min: #min, max: #max,
        }
    }
}

fn table_entries(t: &Table) -> TokenStream {
    let items = t.entries.iter().map(|e| {
        let (raw, name) = (int(e.raw), &e.dbc_name);
        quote!((#raw, #name))
    });
    quote!(&[#(#items),*])
}

/// A number as documentation shows it (shortest form that reads back the same).
fn num(v: f64) -> String {
    format!("{v}")
}

pub fn table(t: &Table) -> TokenStream {
    let name = ident(&t.name);
    let doc = doc_attrs(&format!(
        "The value table of {}.",
        t.users
            .iter()
            .map(|u| format!("`{u}`"))
            .collect::<Vec<_>>()
            .join(", ")
    ));
    let default = t
        .entries
        .iter()
        .position(|e| e.raw == 0)
        .unwrap_or_default();
    let variants = t.entries.iter().enumerate().map(|(i, e)| {
        let v = ident(&e.variant);
        let doc = doc_attrs(&format!("{} \"{}\"", e.raw, e.dbc_name));
        let default = (i == default).then(|| quote!(#[default]));
        quote!(#doc #default #v)
    });
    let n = Literal::usize_unsuffixed(t.entries.len());
    let all = t.entries.iter().map(|e| {
        let v = ident(&e.variant);
        quote!(Self::#v)
    });
    let to_raw = t.entries.iter().map(|e| {
        let (v, raw) = (ident(&e.variant), int(e.raw));
        quote!(Self::#v => #raw)
    });
    let from_raw = t.entries.iter().map(|e| {
        let (v, raw) = (ident(&e.variant), int(e.raw));
        quote!(#raw => Some(Self::#v))
    });
    let names = t.entries.iter().map(|e| {
        let (v, s) = (ident(&e.variant), &e.dbc_name);
        quote!(Self::#v => #s)
    });
    let entries = table_entries(t);
    quote! {
        #doc
        #[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash, serde::Serialize, serde::Deserialize)]
        #[serde(rename_all = "snake_case")]
        pub enum #name { #(#variants),* }

        impl #name {
            /// Every entry, by raw value.
            pub const ALL: [Self; #n] = [#(#all),*];
            /// The raw value the DBC gives this entry.
            pub const fn raw(self) -> i64 { match self { #(#to_raw),* } }
            /// The entry with this raw value.
            pub const fn from_raw(raw: i64) -> Option<Self> {
                match raw { #(#from_raw,)* _ => None }
            }
            /// The entry's name in the DBC.
            pub const fn name(self) -> &'static str { match self { #(#names),* } }
        }

        impl crate::ValueEnum for #name {
            const ENTRIES: &'static [(i64, &'static str)] = #entries;
            fn raw(self) -> i64 { #name::raw(self) }
            fn from_raw(raw: i64) -> Option<Self> { #name::from_raw(raw) }
        }
    }
}

fn signal_doc(s: &SignalDef) -> String {
    let unit = if s.unit.is_empty() {
        String::new()
    } else {
        format!(" {}", s.unit)
    };
    let mut doc = format!(
        "`{}`: {} ..= {}{unit} in steps of {} (bits {}+{}, {}, {}).",
        s.name,
        num(s.min),
        num(s.max),
        num(s.factor),
        s.start_bit,
        s.size,
        if s.is_intel() { "Intel" } else { "Motorola" },
        if s.signed { "signed" } else { "unsigned" },
    );
    if let Some(c) = &s.comment {
        doc.push(' ');
        doc.push_str(c);
    }
    doc
}

fn signal_const(s: &SignalDef, name: &str, tables: &[Table], field: Option<&Field>) -> TokenStream {
    let c = ident(name);
    let (sig_name, unit) = (&s.name, &s.unit);
    let layout = layout_tokens(&s.layout());
    let receivers = s.receivers.iter();
    let values = match field.map(|f| f.kind) {
        Some(Kind::Enum(t)) => table_entries(&tables[t]),
        _ => {
            let mut v = s.value_table.clone();
            v.sort();
            let items = v.iter().map(|(raw, n)| {
                let raw = int(*raw);
                quote!((#raw, #n))
            });
            quote!(&[#(#items),*])
        }
    };
    let doc = doc_attrs(&format!("Metadata of signal `{sig_name}`."));
    quote! {
        #doc
        pub const #c: crate::SignalMeta = crate::SignalMeta {
            name: #sig_name, unit: #unit, layout: #layout,
            receivers: &[#(#receivers),*], values: #values,
        };
    }
}

fn message_doc(d: &MessageDef) -> String {
    let from = d.transmitter.as_deref().unwrap_or("no sender");
    let when = match d.cycle_time_ms {
        Some(ms) => format!("every {ms} ms"),
        None => "on events (no cycle time)".to_string(),
    };
    let e2e = match d.e2e {
        Some(e) => format!(", E2E data ID 0x{:04X}", e.data_id),
        None => String::new(),
    };
    let mut doc = format!(
        "`{}`: 0x{:X}, {} bytes, from {from} {when}{e2e}.",
        d.name, d.id, d.len
    );
    if let Some(c) = &d.comment {
        doc.push_str("\n\n");
        doc.push_str(c);
    }
    doc
}

fn field_tokens(plan: &Plan<'_>, m: &Msg<'_>, f: &Field) -> TokenStream {
    let s = &m.def.signals[f.signal];
    let name = ident(&f.name);
    let ty = match f.kind {
        Kind::Float => quote!(f64),
        Kind::Flag => quote!(bool),
        Kind::Enum(t) => {
            let t = ident(&plan.tables[t].name);
            quote!(#t)
        }
    };
    let doc = doc_attrs(&signal_doc(s));
    quote!(#doc pub #name: #ty)
}

fn send_type(d: &MessageDef) -> TokenStream {
    match &d.send_type {
        SendType::Cyclic => quote!(crate::SendType::Cyclic),
        SendType::Other(s) => quote!(crate::SendType::Other(#s)),
        SendType::Unspecified => quote!(crate::SendType::Unspecified),
    }
}

fn e2e_tokens(m: &Msg<'_>) -> TokenStream {
    let Some(e) = m.def.e2e else {
        return quote!(None);
    };
    let id = int(e.data_id);
    let counter = ident(&m.consts[e.counter.index()]);
    let crc = ident(&m.consts[e.crc.index()]);
    let counter_name = &m.def.signals[e.counter.index()].name;
    let crc_name = &m.def.signals[e.crc.index()].name;
    quote! {
        Some(crate::E2eMeta {
            layout: crate::E2eLayout {
                data_id: #id, counter: Self::#counter.layout, crc: Self::#crc.layout,
            },
            counter_signal: #counter_name,
            crc_signal: #crc_name,
        })
    }
}

/// The statements of `write`, the field initialisers of `read`, and the arms of
/// `signal_value` and `set_signal_value`.
fn codec_parts(m: &Msg<'_>) -> [Vec<TokenStream>; 4] {
    let mut parts: [Vec<TokenStream>; 4] = Default::default();
    for f in &m.fields {
        let field = ident(&f.name);
        let c = ident(&m.consts[f.signal]);
        let i = Literal::usize_unsuffixed(f.signal);
        let (write, read, get, set) = match f.kind {
            Kind::Float => (
                quote!(flagged += crate::field::write_f64(data, &Self::#c, self.#field);),
                quote!(#field: crate::field::read_f64(data, &Self::#c, quality)),
                quote!(#i => Some(self.#field)),
                quote!(#i => { self.#field = physical; true }),
            ),
            Kind::Flag => (
                quote!(crate::field::write_bool(data, &Self::#c, self.#field);),
                quote!(#field: crate::field::read_bool(data, &Self::#c, quality)),
                quote!(#i => Some(crate::field::bool_physical(self.#field))),
                quote!(#i => crate::field::set_bool(&mut self.#field, physical)),
            ),
            Kind::Enum(_) => (
                quote!(crate::field::write_enum(data, &Self::#c, self.#field);),
                quote!(#field: crate::field::read_enum(data, &Self::#c, quality)),
                quote!(#i => Some(crate::field::enum_physical(&Self::#c, self.#field))),
                quote!(#i => crate::field::set_enum(&Self::#c, &mut self.#field, physical)),
            ),
        };
        for (p, t) in parts.iter_mut().zip([write, read, get, set]) {
            p.push(t);
        }
    }
    parts
}

fn message_impl(m: &Msg<'_>) -> TokenStream {
    let name = ident(&m.type_name);
    let [write, read, get, set] = codec_parts(m);
    let has_float = m.fields.iter().any(|f| f.kind == Kind::Float);
    let write_body = match (write.is_empty(), has_float) {
        (true, _) => quote!(let _ = data; 0),
        (false, true) => quote!(let mut flagged = 0u16; #(#write)* flagged),
        (false, false) => quote!(#(#write)* 0),
    };
    let (read_body, get_body, set_body) = if m.fields.is_empty() {
        (
            quote!(let _ = (data, quality); Self {}),
            quote!(let _ = index; None),
            quote!(let _ = (index, physical); false),
        )
    } else {
        (
            quote!(Self { #(#read),* }),
            quote!(match index { #(#get,)* _ => None }),
            quote!(match index { #(#set,)* _ => false }),
        )
    };
    quote! {
        impl crate::Message for #name {
            const META: crate::MessageMeta = crate::MessageMeta {
                name: Self::NAME, id: Self::ID, extended: Self::EXTENDED, len: Self::LEN,
                transmitter: Self::TRANSMITTER, cycle_time_ms: Self::CYCLE_TIME_MS,
                send_type: Self::SEND_TYPE, e2e: Self::E2E, signals: Self::SIGNALS,
            };
            fn write(&self, data: &mut [u8]) -> u16 { #write_body }
            fn read(data: &[u8], quality: &mut crate::Quality) -> Self { #read_body }
            fn signal_value(&self, index: usize) -> Option<f64> { #get_body }
            fn set_signal_value(&mut self, index: usize, physical: f64) -> bool { #set_body }
        }
    }
}

pub fn message(plan: &Plan<'_>, m: &Msg<'_>) -> TokenStream {
    let d = m.def;
    let name = ident(&m.type_name);
    let doc = doc_attrs(&message_doc(d));
    let fields = m.fields.iter().map(|f| field_tokens(plan, m, f));
    let consts = d.signals.iter().enumerate().map(|(i, s)| {
        let field = m.fields.iter().find(|f| f.signal == i);
        signal_const(s, &m.consts[i], &plan.tables, field)
    });
    let all_consts = m.consts.iter().map(|c| {
        let c = ident(c);
        quote!(Self::#c)
    });
    let (msg_name, id, extended, len) = (&d.name, int(d.id), d.extended, int(d.len));
    let transmitter = opt_str(d.transmitter.as_deref());
    let cycle = match d.cycle_time_ms {
        Some(ms) => {
            let ms = int(ms);
            quote!(Some(#ms))
        }
        None => quote!(None),
    };
    let data_id = match d.e2e {
        Some(e) => {
            let id = int(e.data_id);
            quote!(Some(#id))
        }
        None => quote!(None),
    };
    let send = send_type(d);
    let e2e = e2e_tokens(m);
    let imp = message_impl(m);
    quote! {
        #doc
        #[derive(Clone, Copy, Debug, Default, PartialEq, serde::Serialize, serde::Deserialize)]
        pub struct #name { #(#fields),* }

        impl #name {
            pub const NAME: &'static str = #msg_name;
            pub const ID: u32 = #id;
            pub const EXTENDED: bool = #extended;
            /// Payload length, bytes.
            pub const LEN: u8 = #len;
            pub const TRANSMITTER: Option<&'static str> = #transmitter;
            /// `GenMsgCycleTime`, ms; `None` for a message sent on events.
            pub const CYCLE_TIME_MS: Option<u32> = #cycle;
            pub const SEND_TYPE: crate::SendType = #send;
            pub const E2E_DATA_ID: Option<u16> = #data_id;
            /// The E2E fields.
            pub const E2E: Option<crate::E2eMeta> = #e2e;
            #(#consts)*
            /// Every signal, in DBC order (the indices of `signal_value`).
            pub const SIGNALS: &'static [crate::SignalMeta] = &[#(#all_consts),*];
        }

        #imp
    }
}

pub fn bus(plan: &Plan<'_>, source: &str) -> TokenStream {
    let names: Vec<Ident> = plan.messages.iter().map(|m| ident(&m.type_name)).collect();
    let docs = plan
        .messages
        .iter()
        .map(|m| doc_attrs(&format!("`{}`", m.def.name)));
    let keys = plan.messages.iter().map(|m| {
        let (id, ext) = (int(m.def.id), m.def.extended);
        quote!((#id, #ext))
    });
    let nodes = plan.codec.nodes().iter();
    let count = Literal::usize_unsuffixed(plan.messages.len());
    let (network_consts, network_table): (Vec<_>, Vec<_>) = plan
        .codec
        .network_attributes()
        .iter()
        .map(|(n, v)| network_attribute(n, v))
        .unzip();
    quote! {
        /// Every message of the DBC, decoded.
        #[derive(Clone, Copy, Debug, PartialEq, serde::Serialize)]
        pub enum BusMessage { #(#docs #names(#names)),* }

        impl BusMessage {
            /// Identifies a frame by its identifier, checks length and CRC, reads the values.
            pub fn decode(frame: &crate::Frame) -> Result<crate::Decoded<Self>, crate::DecodeError> {
                use crate::Message as _;
                match (frame.id, frame.extended) {
                    #(#keys => #names::decode(frame).map(|d| d.map(Self::#names)),)*
                    _ => Err(crate::DecodeError::UnknownId {
                        id: frame.id, extended: frame.extended,
                    }),
                }
            }
            /// The sealed frame with alive counter `counter`.
            pub fn encode(&self, counter: u8) -> crate::Frame {
                use crate::Message as _;
                match self { #(Self::#names(m) => m.encode(counter)),* }
            }
            /// Writes the values into a runtime payload (see `Message::fill`).
            pub fn fill(&self, payload: &mut crate::Payload) {
                use crate::Message as _;
                match self { #(Self::#names(m) => m.fill(payload)),* }
            }
            pub fn meta(&self) -> &'static crate::MessageMeta {
                match self { #(Self::#names(_) => &<#names as crate::Message>::META),* }
            }
            /// Every message with its default values, in DBC order.
            pub fn defaults() -> [Self; #count] {
                [#(Self::#names(#names::default())),*]
            }
            /// See `Message::signal_value`.
            pub fn signal_value(&self, index: usize) -> Option<f64> {
                use crate::Message as _;
                match self { #(Self::#names(m) => m.signal_value(index)),* }
            }
            /// See `Message::set_signal_value`.
            pub fn set_signal_value(&mut self, index: usize, physical: f64) -> bool {
                use crate::Message as _;
                match self { #(Self::#names(m) => m.set_signal_value(index, physical)),* }
            }
        }

        /// Everything generated from the DBC, for `check_layer`.
        pub const LAYER: crate::Layer = crate::Layer {
            source: #source,
            nodes: &[#(#nodes),*],
            messages: &[#(&<#names as crate::Message>::META),*],
            network: &[#(#network_table),*],
        };

        /// The network attributes (`BA_ "Name" value;`, or the `BA_DEF_DEF_` default).
        pub mod network { #(#network_consts)* }
    }
}

fn network_attribute(name: &str, v: &AttrValue) -> (TokenStream, TokenStream) {
    let c = ident(&const_name(name));
    let doc = doc_attrs(&format!("`{name}`."));
    match v {
        AttrValue::Int(i) => {
            let i = int(*i);
            (
                quote!(#doc pub const #c: i64 = #i;),
                quote!((#name, crate::AttrValue::Int(#i))),
            )
        }
        AttrValue::Float(f) => {
            let f = f64_tokens(*f);
            (
                quote!(#doc pub const #c: f64 = #f;),
                quote!((#name, crate::AttrValue::Float(#f))),
            )
        }
        AttrValue::Str(s) => (
            quote!(#doc pub const #c: &str = #s;),
            quote!((#name, crate::AttrValue::Str(#s))),
        ),
    }
}
