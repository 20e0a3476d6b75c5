"""Build the lip-sync test set in ``tests/data/lipsync/``: English sentences synthesised by
espeak-ng at several voices and speeds, with espeak-ng's own phoneme timings as ground truth.

Timings come from the phoneme events of the libespeak-ng API (``espeak_Initialize`` with
``espeakINITIALIZE_PHONEME_EVENTS``; each ``espeakEVENT_PHONEME`` carries the phoneme
mnemonic and the output sample where the phoneme starts). The command-line ``--pho`` option
only works with MBROLA voices, which Debian ships outside ``main``; the API events work with
the formant voices too. A phoneme ends where the next event (phoneme or end of message)
starts. espeak mnemonics are mapped to ARPAbet by :data:`ESPEAK_TO_ARPABET`; pauses (``_``,
``_:``, ``_!``) become ``SIL``.

Audio is resampled to 16 kHz mono and stored as FLAC; ``truth.json`` holds the text, the
voice, the rate and the phone segments (seconds) of every utterance.

Run: ``.venv/bin/python scripts/make_lipsync_testset.py`` (needs the Debian package
``espeak-ng``).
"""

from __future__ import annotations

import argparse
import ctypes
import json
import subprocess
from fractions import Fraction
from pathlib import Path

import av
import numpy as np

OUT = Path(__file__).resolve().parents[1] / "tests" / "data" / "lipsync"

SENTENCES = (
    "Please bring the blue map to the meeting room.",
    "The children watched the fireworks over the harbor.",
    "Five quiet violins played through the long evening.",
    "My father thinks that the weather will change soon.",
    "Judge Shaw chose a cheap jacket in June.",
    "A big gray goat kicked the gate open.",
    "Seven zebras rested near the river bank.",
    "We should cook the noodles with fresh garlic.",
    "Turn left at the red light and drive north.",
    "Our new office is on the third floor.",
    "How many apples are left in the yellow bowl?",
    "The pilot read the weather report aloud.",
    "Thank you for the lovely flowers and the card.",
    "Ships sail out of the old port every morning.",
    "Can you measure the width of this wooden table?",
    "Tom bought two tickets for the late show.",
    "The boy pushed the heavy box across the floor.",
    "Usually the train leaves at nine thirty.",
    "Warm soup is good on a cold winter night.",
    "Please speak slowly and clearly into the microphone.",
)

#: Sentences of the training set (``--set train``), none of them in :data:`SENTENCES`: the
#: timing corrections of the lip sync are fitted on it (``scripts/fit_lipsync_timing.py``),
#: so that the test set stays unseen.
TRAIN_SENTENCES = (
    "The old man walked his dog along the beach.",
    "She bought fresh bread and milk at the corner shop.",
    "Every autumn the leaves turn orange and fall.",
    "Bring me the thick book from the top shelf.",
    "The quick brown fox jumps over the lazy dog.",
    "We watched the sunset from the hill behind the village.",
    "His voice echoed through the empty hall.",
    "Put the heavy bags down by the front door.",
    "Nobody knew where the treasure was buried.",
    "The teacher asked the pupils to sit quietly.",
    "A thin layer of ice covered the pond.",
    "They played chess until midnight.",
    "My brother fixed the broken chair with glue.",
    "Fish swim slowly in the deep blue water.",
    "Could you pass the salt and pepper, please?",
    "The engine roared as the plane took off.",
    "Sheep were grazing quietly in the green valley.",
    "I found a shiny coin under the sofa.",
    "The museum opens at ten on Sundays.",
    "Vivid dreams woke her twice last night.",
    "Both twins wore matching purple sweaters.",
    "The baker makes fresh rolls every day.",
    "Jack shouted loudly across the busy street.",
    "Rain is falling on the roof of the garage.",
    "The choir sang a beautiful song at the wedding.",
    "We need more wood for the fire tonight.",
    "Gentle waves washed over the smooth pebbles.",
    "The doctor measured his pulse and blood pressure.",
    "Mother poured hot tea into the yellow cups.",
    "A tiny mouse ran behind the kitchen cupboard.",
    "Three thousand people attended the concert.",
    "The thief escaped through the back window.",
    "Please leave your muddy boots outside.",
    "Our neighbour grows tomatoes and beans.",
    "The zoo keeper fed the hungry lions.",
    "Which way is the railway station?",
    "The farmer drove his tractor to the barn.",
    "Math was always my favourite subject at school.",
    "Strong winds damaged several houses on the coast.",
    "The girl with the red scarf waved goodbye.",
    "Join us for lunch on Thursday afternoon.",
    "He measured the garden with a long tape.",
    "The pupils visited a cheese factory.",
    "Wash your hands before every meal.",
    "The knight rode a white horse into battle.",
    "Big black clouds gathered over the mountains.",
    "Steam rose from the bowl of vegetable soup.",
    "I usually jog around the park before breakfast.",
    "The computer screen suddenly went dark.",
    "Paul painted the fence a pale shade of green.",
    "Ducks floated lazily on the calm river.",
    "She hummed a cheerful tune while cooking.",
    "The map shows every path through the forest.",
    "Our flight was delayed by heavy fog.",
    "The author signed copies of her new novel.",
    "Few people live on that remote island.",
    "Mix the flour, sugar and eggs in a bowl.",
    "The judge listened carefully to both sides.",
    "Frogs croaked all night beside the lake.",
    "We thanked the driver and got off the bus.",
)

#: Sentences per language of the other-language sets (issue 17): the transcript is read by
#: espeak-ng's phonemiser (Mandarin pinyin: our table) and aligned as English phones, scored
#: against espeak-ng's own phoneme events. ``tune`` sentences are the ones the language
#: tables were looked at and adjusted on (``--set languages-tune``, not committed);
#: ``test`` sentences are held out (``--set languages``, committed in
#: tests/data/lipsync-languages). Mandarin sentences are (characters, pinyin with tone
#: digits); espeak-ng speaks the characters.
LANGUAGE_SENTENCES: dict[str, dict[str, tuple]] = {
    "de": {
        "tune": (
            "Guten Morgen, wie geht es dir?",
            "Der Hund spielt im großen Garten.",
            "Wir fahren morgen mit dem Zug nach Berlin.",
            "Meine Schwester trinkt gern heißen Tee.",
            "Das Buch liegt auf dem kleinen Tisch.",
            "Fünf Vögel sitzen über der Brücke.",
        ),
        "test": (
            "Am Abend gehen wir oft im Park spazieren.",
            "Mein Bruder kocht heute eine warme Suppe.",
            "Die Kinder spielen fröhlich auf der Wiese.",
            "Bitte öffne das Fenster, es ist sehr warm.",
            "Im Winter fällt in den Bergen viel Schnee.",
            "Wir brauchen noch Milch, Brot und Butter.",
            "Der Lehrer erklärt die Aufgabe noch einmal.",
            "Peter malt ein Bild von seiner Mutter.",
        ),
    },
    "fr": {
        "tune": (
            "Bonjour, comment allez-vous?",
            "Le chat dort sur le petit lit.",
            "Nous partons demain matin pour Paris.",
            "Ma mère boit un café chaud.",
            "Il pleut beaucoup en automne.",
            "Une belle fleur pousse dans le jardin.",
        ),
        "test": (
            "Mon frère aime beaucoup la musique.",
            "Nous avons mangé une pomme verte.",
            "Le bébé dort dans la chambre bleue.",
            "Elle porte une jolie robe rouge.",
            "Le train part à midi pour Lyon.",
            "Je voudrais un verre d'eau, s'il vous plaît.",
            "Les enfants jouent au ballon dans la cour.",
            "Pierre a perdu son parapluie hier soir.",
        ),
    },
    "es": {
        "tune": (
            "Buenos días, ¿cómo estás?",
            "El perro juega en el parque grande.",
            "Mañana vamos a Madrid en tren.",
            "Mi madre bebe un café caliente.",
            "El libro está sobre la mesa pequeña.",
            "Pablo compró fruta en el mercado.",
        ),
        "test": (
            "Mi hermano toca la guitarra por la noche.",
            "Vamos a la playa el próximo verano.",
            "La niña bebe un vaso de leche.",
            "Compramos pan y queso en la tienda.",
            "El gato duerme junto a la ventana.",
            "Me gusta mucho pasear por el bosque.",
            "Pedro escribe una carta a su abuela.",
            "Hace mucho frío en las montañas.",
        ),
    },
    "zh": {
        "tune": (
            ("你好，我们明天去北京。", "ni3 hao3, wo3 men5 ming2 tian1 qu4 Bei3 jing1."),
            ("妈妈在家里做饭。", "ma1 ma5 zai4 jia1 li3 zuo4 fan4."),
            ("今天的天气很好。", "jin1 tian1 de5 tian1 qi4 hen3 hao3."),
            ("他喜欢喝绿茶。", "ta1 xi3 huan5 he1 lü4 cha2."),
            ("我的朋友是老师。", "wo3 de5 peng2 you5 shi4 lao3 shi1."),
            ("请把门关上。", "qing3 ba3 men2 guan1 shang4."),
        ),
        "test": (
            ("爸爸每天早上跑步。", "ba4 ba5 mei3 tian1 zao3 shang5 pao3 bu4."),
            ("我们一起去公园散步吧。", "wo3 men5 yi4 qi3 qu4 gong1 yuan2 san4 bu4 ba5."),
            ("这本书非常有意思。", "zhe4 ben3 shu1 fei1 chang2 you3 yi4 si5."),
            ("小猫在桌子下面玩。", "xiao3 mao1 zai4 zhuo1 zi5 xia4 mian4 wan2."),
            ("学生们正在教室里学习。", "xue2 sheng5 men5 zheng4 zai4 jiao4 shi4 li3 xue2 xi2."),
            ("我想买一杯热咖啡。", "wo3 xiang3 mai3 yi4 bei1 re4 ka1 fei1."),
            ("春天的花园很美丽。", "chun1 tian1 de5 hua1 yuan2 hen3 mei3 li4."),
            ("妹妹喜欢画画和唱歌。", "mei4 mei5 xi3 huan5 hua4 hua4 he2 chang4 ge1."),
        ),
    },
}
#: Voice speed of the other-language set (words per minute).
LANGUAGE_WPM = 160

#: (name, espeak voice, words per minute) of the training set: other voice variants, accents
#: and speeds than the test set's.
TRAIN_VOICES = (
    ("tr_us_m1_150", "en-us+m1", 150),
    ("tr_us_f2_175", "en-us+f2", 175),
    ("tr_us_m6_190", "en-us+m6", 190),
    ("tr_gb_m2_160", "en+m2", 160),
    ("tr_nyc_f4_145", "en-us-nyc+f4", 145),
    ("tr_us_m2_135", "en-us+m2", 135),
    ("tr_us_f1_160", "en-us+f1", 160),
    ("tr_sc_m4_170", "en-gb-scotland+m4", 170),
    ("tr_us_m7_205", "en-us+m7", 205),
    ("tr_gb_f5_150", "en+f5", 150),
)

#: (name, espeak voice, words per minute). Formant voices only: Debian main has no MBROLA
#: voice packages. Three American voices (male, female variant, fast male variant) and one
#: British RP voice.
VOICES = (
    ("us_m_165", "en-us", 165),
    ("us_f3_140", "en-us+f3", 140),
    ("us_m3_200", "en-us+m3", 200),
    ("rp_m_170", "en-gb-x-rp", 170),
)

#: espeak-ng English phoneme mnemonics → ARPAbet (diphthongs and r-coloured vowels by
#: their first element where ARPAbet has no single phone; the scoring then takes the nucleus).
ESPEAK_TO_ARPABET = {
    "_": "SIL", "_:": "SIL", "_!": "SIL", "_^_": "SIL",
    "p": "P", "b": "B", "m": "M", "f": "F", "v": "V", "T": "TH", "D": "DH",
    "t": "T", "d": "D", "t#": "T", "t2": "T", "d#": "D", "*": "DX", "?": "T",
    "k": "K", "g": "G", "N": "NG", "h": "HH", "x": "HH",
    "tS": "CH", "dZ": "JH", "S": "SH", "Z": "ZH",
    "s": "S", "z": "Z", "n": "N", "l": "L", "n-": "N", "m-": "M", "l/": "L", "L": "L",
    "r": "R", "r-": "R", "3": "ER", "3:": "ER", "@r": "ER", "r/": "R",
    "w": "W", "w#": "W", "j": "Y", "W": "W", ";": "Y",
    "a": "AE", "aa": "AE", "a#": "AH", "A:": "AA", "A@": "AA", "A#": "AA", "0": "AA",
    "V": "AH", "VR": "AH", "IR": "IH", "@": "AH", "@2": "AH", "@5": "AH", "@-": "AH",
    "@L": "L", "a2": "AH",
    "aI": "AY", "aI@": "AY", "aI3": "AY", "aI2": "AY", "aU": "AW", "aU@": "AW",
    "e": "EH", "E": "EH", "e@": "EH", "eI": "EY", "E2": "EH", "E3": "EH",
    "i": "IY", "i:": "IY", "i@": "IY", "i@3": "IY", "I": "IH", "I2": "IH", "I#": "IH",
    "O": "AO", "O:": "AO", "O2": "AO", "O@": "AO", "o@": "AO", "0#": "AA", "OI": "OY",
    "oU": "OW", "oU#": "OW", "o": "OW", "@U": "OW",
    "u": "UW", "u:": "UW", "U": "UH", "U@": "UH", "u@": "UW",
}

#: MBROLA diphone voices (Debian contrib/non-free: ``scripts/install-mbrola-voices.sh``) of
#: the leave-one-voice-out set (``--set voices``): (name, espeak-ng voice, words per minute).
MBROLA_VOICES = (
    ("mb_us1_160", "mb-us1", 160),
    ("mb_us2_150", "mb-us2", 150),
    ("mb_us3_175", "mb-us3", 175),
    ("mb_en1_165", "mb-en1", 165),
)
#: The formant voices of the leave-one-voice-out set: five of the training voices (three
#: American, one British, one New York; male and female variants, 145–190 wpm).
FORMANT_LOVO_VOICES = TRAIN_VOICES[:5]
#: Where the MBROLA databases are installed (``/usr/share/mbrola/NAME/NAME``).
MBROLA_DIR = Path("/usr/share/mbrola")
#: Rendered audio of ``--set voices`` (gitignored: the MBROLA voices' licence allows no
#: redistribution, and the set is rebuilt from the voices in a minute).
VOICES_OUT = Path(__file__).resolve().parents[1] / ".cache" / "lipsync-voices"

#: MBROLA phoneme names (SAMPA, as espeak-ng's ``--pho`` writes them for us1/us2/us3 and
#: en1) → ARPAbet; diphthongs by their nucleus as the scoring does, syllabic r/l as ER/L.
MBROLA_TO_ARPABET = {
    "_": "SIL", "p": "P", "p_h": "P", "b": "B", "m": "M", "f": "F", "v": "V", "T": "TH",
    "D": "DH", "t": "T", "t_h": "T", "d": "D", "4": "DX", "k": "K", "k_h": "K", "g": "G",
    "N": "NG", "h": "HH", "tS": "CH", "dZ": "JH", "S": "SH", "Z": "ZH", "s": "S", "z": "Z",
    "n": "N", "l": "L", "l=": "L", "5": "L", "r": "R", "r=": "ER", "3:": "ER", "w": "W",
    "j": "Y", "{": "AE", "A": "AA", "A:": "AA", "Q": "AA", "V": "AH", "@": "AH",
    "AI": "AY", "aI": "AY", "aU": "AW", "E": "EH", "e": "EH", "e@": "EH", "EI": "EY",
    "eI": "EY", "I": "IH", "I@": "IH", "i": "IY", "i:": "IY", "O": "AO", "O2": "AO",
    "O:": "AO", "OI": "OY", "@U": "OW", "U": "UH", "u": "UW", "u:": "UW",
}

#: Phonemes espeak-ng's ``--pho`` names that a voice's database has no diphones for, and
#: the nearest one it has (same ARPAbet phone, so the truth's labels do not change); a key
#: ``"P X"`` renames ``X`` only after ``P`` (us3 has ``l=`` but no ``u-l=``). Without
#: this, ``mbrola -e`` renders each missing diphone as silence (``t-O2 unknown, replaced
#: with _-_``): 14 of the 60 sentences of mb-us3 had a silent gap where the truth says a
#: vowel (issue 17, item 1; docs/lipsync-voices.md).
MBROLA_SUBSTITUTES = {"mb-us3": {"O2": "O", "u l=": "l"}}

_PHONEME_EVENT, _END_EVENT, _SAMPLERATE_EVENT = 7, 6, 8


class _EventId(ctypes.Union):
    _fields_ = [("number", ctypes.c_int), ("name", ctypes.c_char_p),
                ("string", ctypes.c_char * 8)]


class _Event(ctypes.Structure):
    # espeak_EVENT of speak_lib.h (API revision 12)
    _fields_ = [("type", ctypes.c_int), ("unique_identifier", ctypes.c_uint),
                ("text_position", ctypes.c_int), ("length", ctypes.c_int),
                ("audio_position", ctypes.c_int), ("sample", ctypes.c_int),
                ("user_data", ctypes.c_void_p), ("id", _EventId)]


_Callback = ctypes.CFUNCTYPE(ctypes.c_int, ctypes.POINTER(ctypes.c_short), ctypes.c_int,
                             ctypes.POINTER(_Event))


class Espeak:
    """libespeak-ng in synchronous mode with phoneme events."""

    def __init__(self) -> None:
        self.lib = ctypes.CDLL("libespeak-ng.so.1")
        # AUDIO_OUTPUT_SYNCHRONOUS = 2, espeakINITIALIZE_PHONEME_EVENTS = 1
        self.rate = self.lib.espeak_Initialize(2, 0, None, 1)
        self._samples: list[np.ndarray] = []
        self._events: list[tuple[int, str]] = []
        self._cb = _Callback(self._callback)
        self.lib.espeak_SetSynthCallback(self._cb)

    def _callback(self, wav, n, events) -> int:
        if n > 0:
            self._samples.append(np.ctypeslib.as_array(wav, shape=(n,)).copy())
        i = 0
        while events[i].type != 0:
            e = events[i]
            if e.type == _PHONEME_EVENT:
                self._events.append((e.sample, bytes(e.id.string).split(b"\0")[0].decode()))
            i += 1
        return 0

    def synth(self, text: str, voice: str, wpm: int) -> tuple[np.ndarray, list[tuple[int, str]]]:
        """int16 samples at :attr:`rate` and (start sample, mnemonic) phoneme events."""
        if self.lib.espeak_SetVoiceByName(voice.encode()) != 0:
            raise SystemExit(f"espeak-ng voice {voice!r} not available")
        self.lib.espeak_SetParameter(1, wpm, 0)  # espeakRATE, absolute
        self._samples, self._events = [], []
        data = text.encode()
        self.lib.espeak_Synth(data, len(data) + 1, 0, 1, 0, 0, None, None)
        self.lib.espeak_Synchronize()
        samples = np.concatenate(self._samples) if self._samples else np.zeros(0, np.int16)
        return samples, list(self._events)


def synth_mbrola(text: str, voice: str, wpm: int) -> tuple[np.ndarray, int, list[list]]:
    """Speak ``text`` with an MBROLA voice (``mb-us1`` …): espeak-ng writes the phonemes
    and their durations (``--pho``), ``mbrola`` renders exactly those, so the segments
    ``[arpabet, mbrola name, start_s, end_s]`` are the audio's own timing. Returns int16
    samples, their rate and the segments."""
    database = MBROLA_DIR / voice.removeprefix("mb-") / voice.removeprefix("mb-")
    if not database.is_file():
        raise SystemExit(f"MBROLA voice {database} not installed "
                         "(run scripts/install-mbrola-voices.sh as root)")
    pho = subprocess.run(["espeak-ng", "-v", voice, "-s", str(wpm), "-q", "--pho", text],
                         check=True, capture_output=True, text=True).stdout
    pho = substitute_phonemes(pho, MBROLA_SUBSTITUTES.get(voice, {}))
    # no -e: a diphone the database lacks must stop the build, not become silence
    run = subprocess.run(["mbrola", str(database), "-", "-.wav"], input=pho.encode(),
                         capture_output=True)
    if run.returncode or run.stderr.strip():
        raise SystemExit(f"mbrola {voice} on {text!r}: {run.stderr.decode().strip()}")
    wav = run.stdout
    # written to a pipe, mbrola cannot seek back to fill in the sizes of its canonical
    # 44-byte header (RIFF, fmt, data): the rate is read from it, the samples follow it
    if wav[:4] != b"RIFF" or wav[36:40] != b"data":
        raise SystemExit(f"mbrola wrote no canonical WAV header for {voice}")
    rate = int.from_bytes(wav[24:28], "little")
    samples = np.frombuffer(wav[44:44 + (len(wav) - 44) // 2 * 2], dtype="<i2").astype(np.int16)
    out: list[list] = []
    t = 0.0
    for line in pho.splitlines():
        fields = line.split()
        if not fields or fields[0] == ";":
            continue
        name, end = fields[0], t + int(fields[1]) / 1000.0
        if name not in MBROLA_TO_ARPABET:
            raise SystemExit(f"no ARPAbet mapping for MBROLA phoneme {name!r} ({voice})")
        arpa = MBROLA_TO_ARPABET[name]
        if out and arpa == "SIL" and out[-1][0] == "SIL":
            out[-1][3] = round(end, 5)
        elif end > t:
            out.append([arpa, name, round(t, 5), round(end, 5)])
        t = end
    # mbrola ends a few ms early or late of the summed durations: the last segment ends
    # with the audio
    duration = len(samples) / rate
    while out and out[-1][2] >= duration:
        out.pop()
    if out:
        out[-1][3] = round(duration, 5)
    return samples, rate, out


def substitute_phonemes(pho: str, substitutes: dict[str, str]) -> str:
    """``pho`` (MBROLA's text format) with each phoneme of ``substitutes`` renamed, the
    durations and pitch points kept."""
    lines, previous = [], ""
    for line in pho.splitlines():
        name, sep, rest = line.partition("\t")
        renamed = substitutes.get(f"{previous} {name}", substitutes.get(name, name))
        lines.append(renamed + sep + rest)
        previous = renamed if sep else previous
    return "\n".join(lines) + "\n"


def to_arpabet(name: str, language: str = "en") -> list[str]:
    """The ARPAbet phones of an espeak-ng phoneme event (other languages: its nearest model
    phones, :func:`mpeg4fa.speech.languages.arpabet`, e.g. cmn ``iA`` → Y AA)."""
    if language != "en":
        from mpeg4fa.speech.languages import arpabet
        return arpabet(name, language).split()
    if name not in ESPEAK_TO_ARPABET:
        raise SystemExit(f"no ARPAbet mapping for espeak phoneme {name!r}")
    return [ESPEAK_TO_ARPABET[name]]


def segments(events: list[tuple[int, str]], n_samples: int, rate: int,
             language: str = "en") -> list[list]:
    """Phone segments ``[arpabet, espeak, start_s, end_s]``; pauses merged into SIL; an
    event of several model phones (cmn ``iA``, German ``ts``) shares its time evenly
    among them (our choice: espeak-ng gives no time inside a phoneme)."""
    out: list[list] = []
    bounds = [s for s, _ in events[1:]] + [n_samples]
    for (start, name), end in zip(events, bounds, strict=True):
        if end <= start:
            continue
        phones = to_arpabet(name, language)
        if out and phones == ["SIL"] and out[-1][0] == "SIL":
            out[-1][3] = round(end / rate, 5)
            continue
        cuts = np.linspace(start, end, len(phones) + 1)
        for arpa, a, b in zip(phones, cuts[:-1], cuts[1:], strict=True):
            out.append([arpa, name, round(a / rate, 5), round(b / rate, 5)])
    return out


def write_flac(path: Path, samples: np.ndarray, rate: int) -> None:
    """16 kHz mono 16-bit FLAC of int16 ``samples`` at ``rate``."""
    with av.open(str(path), "w", format="flac") as out:
        stream = out.add_stream("flac", rate=16000, layout="mono")
        stream.format = "s16"
        resampler = av.AudioResampler(format="s16", layout="mono", rate=16000)
        frame = av.AudioFrame.from_ndarray(samples.reshape(1, -1), format="s16", layout="mono")
        frame.sample_rate = rate
        frame.time_base = Fraction(1, rate)
        frame.pts = 0
        for chunk in [*resampler.resample(frame), *resampler.resample(None)]:
            for packet in stream.encode(chunk):
                out.mux(packet)
        for packet in stream.encode(None):
            out.mux(packet)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("-o", "--out", type=Path, default=OUT)
    parser.add_argument("--set", choices=("test", "train", "languages", "languages-tune",
                                          "voices"),
                        default="test",
                        help="the committed test set (default), the training set, the "
                             "other-language test set (default out: "
                             "tests/data/lipsync-languages) or its tuning sentences, or the "
                             "leave-one-voice-out set of formant and MBROLA voices "
                             "(default out: .cache/lipsync-voices, gitignored)")
    args = parser.parse_args()
    if args.set == "voices":
        build_voices(VOICES_OUT if args.out == OUT else args.out)
    elif args.set.startswith("languages"):
        if args.set == "languages-tune" and args.out == OUT:
            parser.error("--set languages-tune needs -o DIR (the tuning set is not committed)")
        build_languages(LANGUAGES_OUT if args.out == OUT else args.out,
                        "tune" if args.set == "languages-tune" else "test")
    else:
        build(args.out, train=args.set == "train")
    return 0


LANGUAGES_OUT = OUT.parent / "lipsync-languages"


def build_languages(out: Path, part: str = "test") -> list[dict]:
    """Synthesise the ``part`` ("test" or "tune") sentences of :data:`LANGUAGE_SENTENCES`
    (espeak-ng voice of each language) into ``out`` with a ``truth.json`` like
    :func:`build`'s (plus each utterance's language, and the pinyin of a Mandarin one)."""
    from mpeg4fa.speech.languages import VOICES as LANGUAGE_VOICES

    jobs = []
    pinyin = {}
    for language, parts in LANGUAGE_SENTENCES.items():
        for k, sentence in enumerate(parts[part]):
            name = f"{language}_{part}_{k:02d}"
            text = sentence[0] if isinstance(sentence, tuple) else sentence
            if isinstance(sentence, tuple):
                pinyin[name] = sentence[1]
            jobs.append((name, LANGUAGE_VOICES[language], LANGUAGE_WPM, text, language))
    utterances = synthesise(out, jobs, f"scripts/make_lipsync_testset.py --set "
                            f"{'languages' if part == 'test' else 'languages-tune'}",
                            extra={n: {"pinyin": p} for n, p in pinyin.items()})
    return utterances


#: What ``--set voices`` writes as its generator; a cached set with another one is stale
#: (revision 2: :data:`MBROLA_SUBSTITUTES`, no silent diphone replacement).
VOICES_GENERATOR = "scripts/make_lipsync_testset.py --set voices (revision 2)"


def build_voices(out: Path) -> list[dict]:
    """The leave-one-voice-out set: :data:`TRAIN_SENTENCES` spoken by the formant voices
    :data:`FORMANT_LOVO_VOICES` and the MBROLA voices :data:`MBROLA_VOICES`; every
    utterance records its voice ``family`` (``formant`` or ``diphone``)."""
    jobs = [(f"{voice_name}_{k:02d}", voice, wpm, text, "en")
            for voice_name, voice, wpm in (*FORMANT_LOVO_VOICES, *MBROLA_VOICES)
            for k, text in enumerate(TRAIN_SENTENCES)]
    return synthesise(out, jobs, VOICES_GENERATOR)


def build(out: Path, *, train: bool = False) -> list[dict]:
    """Synthesise the test (or training) set into ``out``; returns its utterances."""
    voices, sentences = (TRAIN_VOICES, TRAIN_SENTENCES) if train else (VOICES, SENTENCES)
    jobs = [(f"{voice_name}_{k:02d}", voice, wpm, text, "en")
            for voice_name, voice, wpm in voices for k, text in enumerate(sentences)]
    return synthesise(out, jobs, "scripts/make_lipsync_testset.py")


def synthesise(out: Path, jobs: list[tuple[str, str, int, str, str]],
               generator: str, extra: dict[str, dict] | None = None) -> list[dict]:
    """Speak every ``(name, voice, wpm, text, language)`` into ``out/NAME.flac`` and write
    ``out/truth.json``; utterances in another language than English record it."""
    out.mkdir(parents=True, exist_ok=True)
    engine = Espeak()
    utterances = []
    for name, voice, wpm, text, language in jobs:
        if voice.startswith("mb-"):
            samples, rate, phones = synth_mbrola(text, voice, wpm)
        else:
            samples, events = engine.synth(text, voice, wpm)
            rate, phones = engine.rate, segments(events, len(samples), engine.rate, language)
        write_flac(out / f"{name}.flac", samples, rate)
        utterances.append({
            "name": name, "file": f"{name}.flac", "text": text,
            **({"language": language} if language != "en" else {}), "voice": voice,
            "family": "diphone" if voice.startswith("mb-") else "formant",
            "wpm": wpm, "duration": round(len(samples) / rate, 5),
            **(extra or {}).get(name, {}), "phones": phones})
    truth = {"generator": generator,
             "timing_source": "libespeak-ng espeakEVENT_PHONEME sample positions (formant "
                              "voices); espeak-ng --pho durations rendered by mbrola "
                              "(MBROLA voices)",
             "utterances": utterances}
    (out / "truth.json").write_text(json.dumps(truth, indent=1) + "\n")
    print(f"{len(utterances)} utterances in {out}")
    return utterances


if __name__ == "__main__":
    raise SystemExit(main())
